"""int8 variants of the shipped ONNX baselines, made with onnxruntime's quantisation tools.

    python -m baselines.quantize                      # ccnn, lgc, otb (and psmnet if shipped)
    python -m baselines.quantize ccnn --calib-crops 4  # one model, fewer calibration crops

For each ``confbench/models/NAME.onnx`` this writes ``confbench/models/NAME-int8.onnx`` and a
sidecar ``NAME-int8.json`` (the fp32 sidecar's conventions plus the quantisation settings and
the fp32 model's sha256, so a changed fp32 model is detectable: ``quantized_from_sha256``).

Method: **static** post-training quantisation (``onnxruntime.quantization.quantize_static``),
QDQ format, activations uint8 (asymmetric), weights int8 per output channel, MinMax
calibration; onnxruntime's graph optimiser fuses the QDQ pairs into ``QLinearConv`` /
integer kernels (VNNI / AMX-int8 where the CPU has them). The output head (the logit
convolution and the sigmoid, :func:`output_head`) stays float32 except for the models in
``QUANTISE_HEAD``, so the confidence keeps its resolution (a uint8 sigmoid has 256 levels:
ties in the AUC ranking), and so do the input convolutions with <= 4 input channels
(:func:`thin_input_convs`: slow as QLinearConv, negligible work in float32). Dynamic quantisation is not used:
it quantises only MatMul/Conv weights and computes activation ranges per call, which for
these all-convolution networks is slower than fp32 on onnxruntime's CPU provider.

Calibration data: crops of the *training* frames (``baselines.data.TRAIN_FRAMES``, OpenCV
SGBM input disparity, RGB for LGC), never the evaluation frames (KITTI, MiddEval3, the
project's sample frames). ``--calib-crops`` 256×256 crops per frame (deterministic positions).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "confbench" / "models"
DEFAULT_MODELS = ("ccnn", "lgc", "otb", "psmnet")
#: models whose output head (logit conv + sigmoid) is quantised too: for CCNN the float head
#: costs most of the int8 gain (a 100-channel dequantisation per pixel) and the uint8 head's
#: AUC stays within 1 % of fp32 on the shared frames (baselines/README.md); the U-Nets keep it
QUANTISE_HEAD = {"ccnn"}
#: models quantised with ``reduce_range`` (7-bit weights) and with their thin input convolutions
#: quantised too. On x86 CPUs without VNNI onnxruntime's u8 x s8 kernels add pairs of products in
#: 16 bits (``vpmaddubsw``, saturating at 2**15 - 1 < 2 * 255 * 127); with 7-bit weights a pair is
#: at most 2 * 255 * 64 < 2**15 on every host. The thin convolutions must be in that set: left
#: float here, onnxruntime (1.32) still fuses them between their DequantizeLinear input and the
#: next QuantizeLinear into QLinearConv with 8-bit weights of its own (measured on lgc-int8, a
#: non-VNNI host: AUC +10 % over fp32 without this, baselines/README.md)
REDUCE_RANGE = {"lgc"}
CROP = 256


def _calibration_feeds(name: str, n_crops: int, shared=None):
    """List of feed dicts (graph input name -> array) from crops of the training frames."""
    import onnxruntime as ort

    from baselines.data import load_training_frames
    from confbench.methods import onnx_models as om

    fp32 = MODELS / f"{name}.onnx"
    spec = om._spec(name if name in om.DEFAULT_SPECS else "onnx", fp32)
    sess = ort.InferenceSession(str(fp32), providers=["CPUExecutionProvider"])
    frames = load_training_frames(shared)
    rng = np.random.default_rng(0)
    feeds = []
    for fr in frames:
        H, W = fr.disp.shape
        for _ in range(n_crops):
            h, w = min(CROP, H // 16 * 16), min(CROP, W // 16 * 16)
            y = int(rng.integers(0, H - h + 1))
            x = int(rng.integers(0, W - w + 1))
            d = om._normalise_disp(fr.disp[y:y + h, x:x + w], spec["normalisation"])
            planes = {"disparity": d[None], "left_image": fr.left[y:y + h, x:x + w].astype(np.float32).transpose(2, 0, 1),
                      "right_image": fr.right[y:y + h, x:x + w].astype(np.float32).transpose(2, 0, 1)}
            xs = np.concatenate([planes[k] for k in spec["inputs"]], 0)
            p = int(spec["pad"])
            if p:
                xs = np.pad(xs, ((0, 0), (p, p), (p, p)))
            feeds.append(om._split_planes(xs, spec, sess))
    if not feeds:
        raise SystemExit(f"quantize: no calibration crops for {name}")
    return feeds


class _Reader:
    """onnxruntime CalibrationDataReader over a list of feed dicts."""

    def __init__(self, feeds):
        self._it = iter(feeds)

    def get_next(self):
        return next(self._it, None)

    def rewind(self):  # pragma: no cover - not used by MinMax
        pass


def output_head(model_path) -> list:
    """Names of the nodes from each graph output back to (and including) the first Conv: the
    logit convolution and the sigmoid. They stay float32: a uint8 sigmoid output would have
    only 256 levels, i.e. massive ties in the confidence ranking that the AUC measures."""
    import onnx

    g = onnx.load(str(model_path)).graph
    producer = {o: n for n in g.node for o in n.output}
    names = []
    for out in g.output:
        n = producer.get(out.name)
        while n is not None:
            names.append(n.name)
            if n.op_type in ("Conv", "ConvTranspose"):
                break
            n = next((producer[i] for i in n.input if i in producer), None)
    return names


def thin_input_convs(model_path, max_channels: int = 4) -> list:
    """Names of the Conv nodes with at most ``max_channels`` input channels (the input
    convolutions). They stay float32: onnxruntime's QLinearConv is slow there (profiled on
    ccnn-int8: the 1-channel first layer took 28 % of the time for < 1 % of the MACs)."""
    import onnx
    from onnx import numpy_helper

    g = onnx.load(str(model_path)).graph
    inits = {i.name: i for i in g.initializer}
    names = []
    for n in g.node:
        if n.op_type == "Conv" and len(n.input) > 1 and n.input[1] in inits:
            w = numpy_helper.to_array(inits[n.input[1]])
            if w.ndim == 4 and w.shape[1] <= max_channels:
                names.append(n.name)
    return names


def quantize_model(name: str, n_crops: int = 3, shared=None) -> Path:
    """Write ``NAME-int8.onnx`` + sidecar next to ``NAME.onnx``; returns the int8 path."""
    import onnxruntime
    from onnxruntime.quantization import (CalibrationMethod, QuantFormat, QuantType,
                                          quantize_static)
    from onnxruntime.quantization.shape_inference import quant_pre_process

    from confbench.checksum import sha256_file

    src = MODELS / f"{name}.onnx"
    if not src.is_file():
        raise SystemExit(f"quantize: {src.relative_to(ROOT)} not found (nothing to quantise)")
    dst = MODELS / f"{name}-int8.onnx"
    feeds = _calibration_feeds(name, n_crops, shared)
    with tempfile.TemporaryDirectory() as td:
        pre = Path(td) / "pre.onnx"
        quant_pre_process(str(src), str(pre), skip_symbolic_shape=True)  # ONNX shape inference (symbolic fails on lgc)
        keep_float = (([] if name in QUANTISE_HEAD else output_head(pre))
                      + ([] if name in REDUCE_RANGE else thin_input_convs(pre)))
        quantize_static(str(pre), str(dst), _Reader(feeds), quant_format=QuantFormat.QDQ,
                        activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                        per_channel=True, calibrate_method=CalibrationMethod.MinMax,
                        nodes_to_exclude=keep_float, reduce_range=name in REDUCE_RANGE)
    side_src = src.with_suffix(".json")
    side = json.loads(side_src.read_text()) if side_src.exists() else {}
    side.update({
        "name": f"{name}-int8",
        "quantized_from": f"{name}.onnx",
        "quantized_from_sha256": sha256_file(src),
        "quantization": {
            "tool": f"onnxruntime.quantization.quantize_static (onnxruntime {onnxruntime.__version__})",
            "format": "QDQ", "activations": "uint8 asymmetric (per tensor)",
            "weights": ("int8 symmetric per output channel"
                        + (", reduce_range (7-bit)" if name in REDUCE_RANGE else "")),
            "calibration": "MinMax",
            "calibration_data": f"{n_crops} crops of {CROP}x{CROP} (or smaller) per training frame "
                                "(baselines.data.TRAIN_FRAMES, SGBM input); no evaluation frame",
            "calibration_crops": len(feeds),
            "float32_nodes": keep_float,
            "script": "python -m baselines.quantize",
        },
        "sha256": sha256_file(dst),
    })
    dst.with_suffix(".json").write_text(json.dumps(side, indent=2) + "\n")
    return dst


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="*", help=f"default: those of {DEFAULT_MODELS} that are shipped")
    ap.add_argument("--calib-crops", type=int, default=3, help="crops per training frame")
    ap.add_argument("--shared", default=None, help="shared data folder (default ../shared/data)")
    a = ap.parse_args(argv)
    names = a.models or [n for n in DEFAULT_MODELS if (MODELS / f"{n}.onnx").is_file()]
    for n in names:
        out = quantize_model(n, a.calib_crops, a.shared)
        print(f"{n}: wrote {out.relative_to(ROOT)} ({out.stat().st_size / 1e6:.2f} MB)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
