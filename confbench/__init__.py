"""confbench: benchmark stereo disparity-confidence estimation.

The Python API (the CLI is built on the same calls)::

    import confbench as cb

    d = cb.read_disparity("preds/000046_10.png", fmt="kitti")      # float32 px, NaN = invalid
    gt = cb.read_disparity("kitti2015/training/disp_occ_0/000046_10.png")
    conf = cb.methods.get("ddcv", sigma=3)                          # a configured method
    cb.methods.get("da")(d)                                         # on a disparity map alone, or on
    conf(cb.Inputs(disparity=d, reldepth=prior))                    # the maps it needs
    cb.evaluate(d, gt, my_confidence, protocol="poggi")["auc"]      # one frame, or lists of frames
    cb.run(cb.load_config("my.toml"), "runs/mine")                  # a whole benchmark -> results folder
    meta, per_frame, summary, curves = cb.read_results("runs/mine")

``confbench.methods.get(name, **params)`` builds a method (parameters checked);
``confbench.methods.names()`` lists them; ``cb.datasets.get(name)`` gives a dataset adapter.
"""
__version__ = "0.1.0"

from ._environment import refuse_unsupported as _refuse_unsupported

# an unsupported Python or dependency version is one line here, before any of it is used (#37)
_refuse_unsupported()

_LAZY = {
    "evaluate": ("confbench.api", "evaluate"),
    "read_disparity": ("confbench.io.disparity", "read_disparity"),
    "write_disparity": ("confbench.io.disparity", "write_disparity"),
    "run": ("confbench.run", "run"),
    "read_results": ("confbench.results", "read_results"),
    "load_config": ("confbench.config", "load_config"),
    "get_protocol": ("confbench.metrics.protocol", "get_protocol"),
    "Inputs": ("confbench.frame", "Inputs"),
}

__all__ = ["__version__", "methods", "datasets", *_LAZY]


def __getattr__(name):  # lazy: `import confbench` stays cheap (no numpy/cv2 until used)
    import importlib

    if name in _LAZY:
        mod, attr = _LAZY[name]
        return getattr(importlib.import_module(mod), attr)
    if name in ("methods", "datasets", "metrics", "inputs", "io", "reldepth", "report"):
        return importlib.import_module(f"confbench.{name}")
    raise AttributeError(f"module 'confbench' has no attribute {name!r}")
