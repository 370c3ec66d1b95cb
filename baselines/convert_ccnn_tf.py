"""Convert the official CCNN TensorFlow-1 checkpoint to ONNX (no torch needed).

Run with a Python that has ``tensorflow`` (e.g. tensorflow-cpu 2.21.0 in a separate venv),
``numpy`` and ``onnx``::

    /tmp/tfvenv/bin/python baselines/convert_ccnn_tf.py \
        /work/shared/data/ccnn-official/checkpoint/CCNN.model-595140 /tmp/ccnn_official.onnx

The graph: input ``disparity`` float32 (N, 1, H, W) holding the RAW disparity
values (uint8 AD-CENSUS values as floats, NOT divided by 255 -- measured: that
is what reproduces the official output PNGs), already zero-padded by 4 pixels
on every side; four 3x3 valid conv-64 + ReLU, 1x1 conv-100 + ReLU twice, 1x1
conv -> logit, sigmoid; output ``confidence`` (N, 1, H-8, W-8) in [0, 1].
A JSON sidecar (same stem) records the conventions for confbench's ``ccnn``
method (``normalisation: raw``, ``pad: 4``). Do not commit the converted file.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

# the layer list and the ONNX graph are confbench's own (the `ccnn-official` method builds the same model)
from confbench.models.ccnn_official import LAYERS, build_onnx  # noqa: E402,F401


def read_checkpoint(path: str) -> dict:
    """{layer: (weights OIHW float32, biases float32)} from the TF checkpoint."""
    import tensorflow as tf

    r = tf.train.load_checkpoint(path)
    names = r.get_variable_to_shape_map()
    out = {}
    for layer in LAYERS:
        wn, bn = f"CCNN/{layer}/weights", f"CCNN/{layer}/biases"
        if wn not in names or bn not in names:
            raise SystemExit(f"{path}: checkpoint lacks {wn} / {bn} (has {sorted(names)})")
        w = np.asarray(r.get_tensor(wn), np.float32).transpose(3, 2, 0, 1)  # HWIO -> OIHW
        out[layer] = (np.ascontiguousarray(w), np.asarray(r.get_tensor(bn), np.float32))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("checkpoint")
    ap.add_argument("out", type=Path)
    a = ap.parse_args(argv)
    import onnx

    m = build_onnx(read_checkpoint(a.checkpoint))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(m, str(a.out))
    sha = hashlib.sha256(a.out.read_bytes()).hexdigest()
    side = {"name": "ccnn-official", "source": "official CCNN TF1 checkpoint (fabiotosi92/CCNN-Tensorflow)",
            "checkpoint": str(a.checkpoint), "inputs": ["disparity"], "outputs": ["confidence"],
            "normalisation": "raw", "pad": 4, "multiple": 1, "radius": 4,
            "notes": "feed RAW disparity values (uint8 AD-CENSUS as float), zero-padded by 4; sigmoid output",
            "sha256": sha}
    a.out.with_suffix(".json").write_text(json.dumps(side, indent=2))
    print(f"wrote {a.out} (sha256 {sha[:16]}...)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
