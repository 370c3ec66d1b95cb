"""``ccnn-official``: the official CCNN weights (Poggi & Mattoccia, BMVC 2016), converted locally to ONNX.

The weights are not shipped (they belong to the reference implementation,
fabiotosi92/CCNN-Tensorflow); create them once from the TensorFlow-1
checkpoint ``CCNN.model-595140`` (no TensorFlow needed: the checkpoint is
read with :mod:`confbench.models.tfcheckpoint`; the converter is :mod:`confbench.models.ccnn_official`)::

    confbench models convert ccnn-official --checkpoint DIR   # DIR holds CCNN.model-595140.index/.data-*

which writes ``ccnn-official.onnx`` and its JSON sidecar into the model cache
(the first folder of ``$CONFBENCH_MODELS``, else ``$CONFBENCH_CACHE/models``
or ``~/.cache/confbench/models``; see :mod:`confbench.models.registry`).

Graph (:func:`build_onnx`): input ``disparity`` (N, 1, H+8, W+8) in **raw**
pixels (the official network was trained on uint8 AD-CENSUS values, not /255:
measured, this reproduces the official output PNGs to 1/65535), four 3x3
valid conv-64 + ReLU, 1x1 conv-100 + ReLU twice, 1x1 conv, sigmoid; output
``confidence`` (N, 1, H, W) in [0, 1], higher = more likely correct. The
method zero-pads by 4 px and fills NaN with 0, like ``ccnn``.

Weights lookup, in order: the ``model`` parameter (an .onnx path); the model
cache; the ``checkpoint`` parameter (converted in memory into a temporary
file); otherwise the method is *unavailable* (MissingInputError, a clean
skip naming the command above).
"""
from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Optional


from ..errors import ConfbenchError, MissingInputError
from ..frame import Inputs
from .base import register_method

from ..models.ccnn_official import CREATE, FILENAME, NAME, convert


def cached_path() -> Optional[Path]:
    """``ccnn-official.onnx`` in the model cache folders, or None."""
    from ..models.registry import model_dirs

    for d in model_dirs():
        if (d / FILENAME).is_file():
            return d / FILENAME
    return None


_FROM_CKPT = {}


def resolve_weights(model=None, checkpoint=None) -> Path:
    """The ONNX file to run (see the module docstring for the order); MissingInputError when there is none."""
    if model:
        p = Path(model)
        if not p.is_file():
            raise MissingInputError(NAME, "weights", f"model file {p} not found; create it with {CREATE}")
        return p
    p = cached_path()
    if p is not None:
        return p
    if checkpoint:
        from ..models.tfcheckpoint import checkpoint_prefix

        prefix = checkpoint_prefix(checkpoint)
        if not Path(str(prefix) + ".index").is_file():
            raise MissingInputError(NAME, "weights", f"checkpoint {prefix.name}.index not found; pass checkpoint= "
                                                       f"the official CCNN.model-595140 prefix or its folder")
        key = str(prefix)
        if key not in _FROM_CKPT:
            d = Path(tempfile.mkdtemp(prefix="confbench-ccnn-official-"))
            _FROM_CKPT[key] = convert(prefix, d)
        return _FROM_CKPT[key]
    raise MissingInputError(NAME, "weights", f"no converted weights in the model cache; create them once with "
                                               f"{CREATE}")


def _info(**params) -> dict:
    from ..models.registry import where_found

    try:
        p = resolve_weights(params.get("model"), params.get("checkpoint"))
    except ConfbenchError as exc:
        return {"model_missing": True, "create": CREATE, "reason": str(exc)}
    from ..models.sidecar import read_sidecar
    from ..checksum import sha256_file

    d = {"model_path": str(p) if params.get("model") else f"{p.name} {where_found(p)}",
         "model_sha256": sha256_file(p)}
    side = read_sidecar(p)
    if side:  # not "model_provenance": that key means "trained here" to `confbench methods`
        d["weights_provenance"] = side
    return d


@register_method(NAME, family="learned-onnx", needs={"disparity"}, higher_is_better=True,
                 description="CCNN with the OFFICIAL weights (595,140 iterations on KITTI 2012), converted locally "
                             "(confbench models convert ccnn-official --checkpoint DIR), via onnxruntime",
                 provenance="official checkpoint of fabiotosi92/CCNN-Tensorflow; not shipped", info=_info)
def ccnn_official(inputs: Inputs, model=None, checkpoint=None, threads: int = 0, providers=None, tile="auto",
                  overlap: Optional[int] = None):
    """The official CCNN's confidence (raw-pixel disparity, zero-padded by 4), float32 (H, W) in [0, 1]."""
    from .onnx_models import _prepare, _spec, run_file

    path = resolve_weights(model, checkpoint)
    spec = _spec("ccnn", path, normalisation="raw", pad=4)
    return run_file(path, _prepare(inputs, spec, "ccnn"), spec, threads, providers, tile, overlap)

