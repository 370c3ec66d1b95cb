"""Run configuration: what to evaluate (datasets x inputs x methods) and how.

* :mod:`~confbench.config.spec` — :class:`RunConfig` and its parts, and the TOML loader;
* :mod:`~confbench.config.flags` — the command-line flags as the same RunConfig, with every
  override of a config file said.
"""
from .flags import config_from_args, parse_pred, protocol_from_args, reldepth_spec, split_csv
from .spec import DatasetSpec, MethodSpec, RunConfig, expand_env, load_config

__all__ = ["RunConfig", "DatasetSpec", "MethodSpec", "load_config", "expand_env", "config_from_args", "parse_pred",
           "protocol_from_args", "reldepth_spec", "split_csv"]
