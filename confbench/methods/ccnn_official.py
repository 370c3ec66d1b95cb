"""``ccnn-official``: the official CCNN weights (Poggi & Mattoccia, BMVC 2016), converted locally to ONNX.

The weights are not shipped (they belong to the reference implementation,
fabiotosi92/CCNN-Tensorflow); create them once from the TensorFlow-1
checkpoint ``CCNN.model-595140`` (no TensorFlow needed: the checkpoint is
read with :mod:`confbench.tfcheckpoint`)::

    confbench models convert ccnn-official --checkpoint DIR   # DIR holds CCNN.model-595140.index/.data-*

which writes ``ccnn-official.onnx`` and its JSON sidecar into the model cache
(the first folder of ``$CONFBENCH_MODELS``, else ``$CONFBENCH_CACHE/models``
or ``~/.cache/confbench/models``; see :mod:`confbench.reldepth.models`).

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

import hashlib
import tempfile
from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import ConfbenchError, MissingInputError
from ..frame import Inputs
from .base import register_method

NAME = "ccnn-official"
FILENAME = "ccnn-official.onnx"
LAYERS = ["conv1", "conv2", "conv3", "conv4", "fully_connected_1", "fully_connected_2", "prediction"]
CREATE = "confbench models convert ccnn-official --checkpoint DIR  (DIR: the official CCNN.model-595140 checkpoint)"
PAPER_ITERATIONS = 595140


def weights_from_checkpoint(path) -> dict:
    """{layer: (weights OIHW float32, biases float32)} from the official TF checkpoint (numpy reader)."""
    from ..errors import FormatError
    from ..tfcheckpoint import checkpoint_prefix, read_checkpoint

    t = read_checkpoint(path)
    out = {}
    for layer in LAYERS:
        wn, bn = f"CCNN/{layer}/weights", f"CCNN/{layer}/biases"
        if wn not in t or bn not in t:
            raise FormatError(checkpoint_prefix(path), f"checkpoint lacks {wn} / {bn} (has {sorted(t)}); expected the "
                                                       f"official CCNN checkpoint")
        w = np.asarray(t[wn], np.float32).transpose(3, 2, 0, 1)  # HWIO -> OIHW
        out[layer] = (np.ascontiguousarray(w), np.asarray(t[bn], np.float32))
    return out


def build_onnx(weights: dict, opset: int = 17):
    """The CCNN graph (valid convolutions, sigmoid) for ``weights`` as an ``onnx.ModelProto``."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    nodes, inits = [], []
    x = "disparity"
    for layer in LAYERS:
        w, b = weights[layer]
        inits += [numpy_helper.from_array(w, f"{layer}.weight"), numpy_helper.from_array(b, f"{layer}.bias")]
        y = f"{layer}.out"
        nodes.append(helper.make_node("Conv", [x, f"{layer}.weight", f"{layer}.bias"], [y],
                                      kernel_shape=list(w.shape[2:]), pads=[0, 0, 0, 0], strides=[1, 1]))
        x = y
        if layer != "prediction":
            nodes.append(helper.make_node("Relu", [x], [x + ".relu"]))
            x = x + ".relu"
    nodes.append(helper.make_node("Sigmoid", [x], ["confidence"]))
    g = helper.make_graph(
        nodes, "ccnn_official", [helper.make_tensor_value_info("disparity", TensorProto.FLOAT, ["N", 1, "H", "W"])],
        [helper.make_tensor_value_info("confidence", TensorProto.FLOAT, ["N", 1, "Hout", "Wout"])], inits)
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", opset)], producer_name="confbench")
    m.ir_version = 8
    onnx.checker.check_model(m)
    return m


def sidecar(onnx_bytes: bytes, checkpoint_name: str) -> dict:
    return {"name": NAME, "source": "official CCNN TF1 checkpoint (fabiotosi92/CCNN-Tensorflow, "
                                    "Poggi & Mattoccia BMVC 2016)",
            "checkpoint": checkpoint_name, "iterations": PAPER_ITERATIONS,
            "paper_training": "KITTI 2012 training frames 0-19 (AD-CENSUS input), 14 epochs, batch 64",
            "inputs": ["disparity"], "outputs": ["confidence"], "normalisation": "raw", "pad": 4, "multiple": 1,
            "radius": 4, "notes": "feed RAW disparity values (pixels; AD-CENSUS uint8 in training), zero-padded by 4; "
                                  "sigmoid output", "converted_with": "confbench.tfcheckpoint (numpy, no TensorFlow)",
            "sha256": hashlib.sha256(onnx_bytes).hexdigest()}


def convert(checkpoint, out_dir) -> Path:
    """Write ``ccnn-official.onnx`` + ``.json`` from the official checkpoint into ``out_dir``; returns the .onnx path."""
    from ..atomic import atomic_write_bytes, atomic_write_json
    from ..tfcheckpoint import checkpoint_prefix

    data = build_onnx(weights_from_checkpoint(checkpoint)).SerializeToString()
    out = Path(out_dir) / FILENAME
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, data)
    atomic_write_json(out.with_suffix(".json"), sidecar(data, checkpoint_prefix(checkpoint).name))
    return out


def cached_path() -> Optional[Path]:
    """``ccnn-official.onnx`` in the model cache folders, or None."""
    from ..reldepth.models import model_dirs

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
        from ..tfcheckpoint import checkpoint_prefix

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
    from ..reldepth.models import where_found

    try:
        p = resolve_weights(params.get("model"), params.get("checkpoint"))
    except ConfbenchError as exc:
        return {"model_missing": True, "create": CREATE, "reason": str(exc)}
    from .onnx_models import read_sidecar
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
    from .onnx_models import _prepare, _spec, get_session, run_model

    path = resolve_weights(model, checkpoint)
    spec = _spec("ccnn", path, normalisation="raw", pad=4)
    sess = get_session(path, threads, providers)
    return run_model(sess, _prepare(inputs, spec, "ccnn"), spec, tile=tile, overlap=overlap)

