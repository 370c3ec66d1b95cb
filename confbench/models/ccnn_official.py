"""The official CCNN weights (Poggi & Mattoccia, BMVC 2016): TF1 checkpoint -> ONNX, with numpy only.

Graph (:func:`build_onnx`): input ``disparity`` (N, 1, H+8, W+8) in **raw** pixels, four 3x3
valid conv-64 + ReLU, 1x1 conv-100 + ReLU twice, 1x1 conv, sigmoid; output ``confidence``
(N, 1, H, W) in [0, 1]. The method that runs it is :mod:`confbench.methods.ccnn_official`.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

NAME = "ccnn-official"
FILENAME = "ccnn-official.onnx"
LAYERS = ["conv1", "conv2", "conv3", "conv4", "fully_connected_1", "fully_connected_2", "prediction"]
CREATE = "confbench models convert ccnn-official --checkpoint DIR  (DIR: the official CCNN.model-595140 checkpoint)"
PAPER_ITERATIONS = 595140


def weights_from_checkpoint(path) -> dict:
    """{layer: (weights OIHW float32, biases float32)} from the official TF checkpoint (numpy reader)."""
    from ..errors import FormatError
    from .tfcheckpoint import checkpoint_prefix, read_checkpoint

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
    from .tfcheckpoint import checkpoint_prefix

    data = build_onnx(weights_from_checkpoint(checkpoint)).SerializeToString()
    out = Path(out_dir) / FILENAME
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, data)
    atomic_write_json(out.with_suffix(".json"), sidecar(data, checkpoint_prefix(checkpoint).name))
    return out
