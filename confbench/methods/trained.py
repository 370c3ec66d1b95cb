"""Methods for the models a user trained with ``confbench train``: ``ccnn@NAME``, ``lgc@NAME``, ``otb@NAME``,
``sednet-head@NAME``.

``confbench train KIND --name NAME`` writes ``KIND@NAME.onnx`` and its sidecar ``KIND@NAME.json``
into the model cache (:func:`confbench.models.registry.model_dirs`). The first time a run asks
for the method ``KIND@NAME`` it is registered from that file (:data:`METHODS.resolvers`), with
the conventions of the built-in ``KIND`` (:mod:`confbench.methods.onnx_models`; inputs, padding
and normalisation from the sidecar; ``sednet-head``: :func:`confbench.methods.sednet.sednet_head`). Its run.json record carries the model file, its sha256 and
the sidecar as ``model_provenance`` (iterations, schedule, the frames trained on), which the
tables show (:mod:`confbench.report.columns`) and planning uses to refuse evaluating the model
on its own training frames (:mod:`confbench.run.training_frames`).

A name of that shape with no file is a one-line error naming the cache folders, the trained
models found there (did-you-mean) and the command that creates it.
"""
from __future__ import annotations

import difflib
import re
from pathlib import Path
from typing import List, Optional

from ..errors import ConfigError
from ..frame import Inputs
from .base import METHODS, register_method

KINDS = ("ccnn", "lgc", "otb", "sednet-head")
NAME_RE = re.compile(r"^(ccnn|lgc|otb|sednet-head)@([A-Za-z0-9][A-Za-z0-9._-]*)$")
_NEEDS = {"ccnn": {"disparity"}, "lgc": {"disparity", "left_image"}, "otb": {"disparity"},
          "sednet-head": {"disparity", "stack"}}


def trained_path(method: str) -> Optional[Path]:
    """``KIND@NAME.onnx`` in the model cache folders (first found), or None."""
    from ..models.registry import model_dirs

    for d in model_dirs():
        if (d / f"{method}.onnx").is_file():
            return d / f"{method}.onnx"
    return None


def trained_names() -> List[str]:
    """Every ``KIND@NAME`` model in the cache folders."""
    from ..models.registry import model_dirs

    found = set()
    for d in model_dirs():
        if d.is_dir():
            found.update(p.stem for p in d.glob("*@*.onnx") if NAME_RE.match(p.stem))
    return sorted(found)


def _register(method: str, kind: str) -> None:
    from ..checksum import sha256_file
    from ..models.registry import where_found
    from ..models.sidecar import read_sidecar
    from .onnx_models import _prepare, _spec, run_file

    def path() -> Path:
        p = trained_path(method)
        if p is None:
            raise ConfigError(f"method '{method}': {method}.onnx is no longer in the model cache")
        return p

    if kind == "sednet-head":
        from .sednet import DEFAULT_MAXDISP, sednet_head

        def run(inputs: Inputs, maxdisp: float = DEFAULT_MAXDISP, nan_policy: str = "lowest", threads: int = 1):
            return sednet_head(inputs, maxdisp=maxdisp, nan_policy=nan_policy, model=str(path()), threads=threads)
    else:
        def run(inputs: Inputs, threads: int = 0, providers=None, tile="auto", overlap: Optional[int] = None):
            p = path()
            spec = _spec(kind, p)
            return run_file(p, _prepare(inputs, spec, kind), spec, threads, providers, tile, overlap)

    def info(**params) -> dict:
        p = path()
        return {"model_path": f"{p.name} {where_found(p)}", "model_sha256": sha256_file(p),
                "model_provenance": read_sidecar(p), "trained_model": method}

    run.__name__ = method.replace("@", "_at_")
    register_method(method, family="learned-onnx", needs=_NEEDS[kind], higher_is_better=True, auto=False,
                    description=f"{kind} trained by `confbench train {kind} --name "
                                f"{method.split('@', 1)[1]}` (its sidecar says on what), via onnxruntime",
                    provenance=f"{method}.json in the model cache", info=info)(run)


def resolve(name: str) -> bool:
    """Registry resolver: register ``KIND@NAME`` from the model cache; False for other names."""
    m = NAME_RE.match(name)
    if "@" not in name:
        return False
    if not m:
        raise ConfigError(f"method '{name}': a trained model is named KIND@NAME with KIND one of {', '.join(KINDS)} "
                          f"and NAME of letters, digits, '.', '_', '-'")
    if trained_path(name) is None:
        from ..models.registry import model_dirs

        have = trained_names()
        close = difflib.get_close_matches(name, have, n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        raise ConfigError(f"method '{name}': no {name}.onnx in the model cache ({', '.join(map(str, model_dirs()))})"
                          f"{hint} (trained models: {', '.join(have) or 'none'}); create it with `confbench train "
                          f"{m.group(1)} --name {m.group(2)} ...`")
    _register(name, m.group(1))
    return True


METHODS.resolvers.append(resolve)
