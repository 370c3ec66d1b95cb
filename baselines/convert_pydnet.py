"""Convert PyDNet++ (``optimized_pydnet++.tflite``) to the ONNX graph shipped as ``confbench/models/pydnet++.onnx``.

Dev-only, run once (the package only ships the result)::

    python -m venv /tmp/conv && /tmp/conv/bin/pip install tf2onnx tensorflow-cpu==2.21.0
    python baselines/convert_pydnet.py ../shared/models/pydnet++/optimized_pydnet++.tflite \\
        --tf2onnx-python /tmp/conv/bin/python --verify ../shared/data

Three steps:

1. ``tf2onnx`` (``python -m tf2onnx.convert --tflite ... --opset 17``, in the
   interpreter given by ``--tf2onnx-python``: TensorFlow need not be installed
   in confbench's environment);
2. :func:`emulate_hybrid_convs` rewrites the graph so it computes what TFLite
   computes. The TFLite file is *dynamic-range quantised*: 35 of its 39
   convolutions have int8 weights (one scale per tensor) and float
   activations, and TFLite's "hybrid" CONV_2D kernel quantises its float input
   on the fly: per batch item, ``range = max|x|``, ``q = round(x * (127 /
   range))`` (half away from zero, clamped to +-127), an int8 x int8 -> int32
   convolution, then ``acc * ((range / 127) * w_scale) + bias``. tf2onnx
   instead dequantises the weights and convolves in float, which is why its
   output differs from TFLite's by up to 45 (of ~320) on KITTI 2015 000046.
   The rewrite replaces each ``DequantizeLinear -> Conv`` by exactly that
   arithmetic with standard ONNX ops (Abs, ReduceMax, Floor, ``ConvInteger``,
   ...), so the integer accumulation is exact like TFLite's.
3. ``--verify DATA``: runs both on the shared frames (RGB / 255 at 640x448) and
   prints the largest difference per output (needs ``ai-edge-litert`` and
   ``onnxruntime``); ``--sidecar`` writes the provenance JSON with the sha256s
   and these figures.

TFLite reference: the interpreter *without* its default XNNPACK delegate
(``OpResolverType.BUILTIN_WITHOUT_DEFAULT_DELEGATES``, equal to TFLite's
reference kernels within 6e-5). The XNNPACK delegate quantises activations
differently and differs from the reference kernels by up to 40 on the same
frame; confbench's ``tflite`` provider therefore runs without it by default.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

INPUT_HW = (448, 640)
#: shared frames the conversion is verified on (relative to the shared data folder)
VERIFY_FRAMES = (
    "kitti2015/training/image_2/000046_10.png",
    "kitti2015/training/image_2/000005_10.png",
    "middlebury/MiddEval3/trainingQ/Motorcycle/im0.png",
    "middlebury/MiddEval3/trainingH/Teddy/im0.png",
)


from confbench.models.pydnet_convert import convert_pydnet, emulate_hybrid_convs  # noqa: E402,F401


def load_rgb_input(path: Path) -> np.ndarray:
    """The network input for an image file: RGB / 255 resized bilinearly to 640x448, (1, 448, 640, 3) float32."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise SystemExit(f"{path}: cannot be read as an image")
    rgb = img[:, :, ::-1].astype(np.float32)
    x = cv2.resize(rgb, (INPUT_HW[1], INPUT_HW[0]), interpolation=cv2.INTER_LINEAR) / np.float32(255.0)
    return np.ascontiguousarray(x[None], np.float32)


def tflite_outputs(tflite: Path, x: np.ndarray, xnnpack: bool = False):
    from ai_edge_litert.interpreter import Interpreter, OpResolverType

    rt = OpResolverType.AUTO if xnnpack else OpResolverType.BUILTIN_WITHOUT_DEFAULT_DELEGATES
    it = Interpreter(model_path=str(tflite), experimental_op_resolver_type=rt, num_threads=1)
    it.allocate_tensors()
    it.set_tensor(it.get_input_details()[0]["index"], x)
    it.invoke()
    return [it.get_tensor(o["index"]).copy() for o in it.get_output_details()]


def onnx_outputs(onnx_path: Path, x: np.ndarray):
    import onnxruntime as ort

    s = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    return s.run(None, {s.get_inputs()[0].name: x})


def verify(tflite: Path, onnx_path: Path, data: Path) -> list:
    """Per shared frame: max |ONNX - TFLite| per output and max |TFLite| (one dict per frame)."""
    rows = []
    for rel in VERIFY_FRAMES:
        f = data / rel
        if not f.is_file():
            continue
        x = load_rgb_input(f)
        a, b = onnx_outputs(onnx_path, x), tflite_outputs(tflite, x)
        xn = tflite_outputs(tflite, x, xnnpack=True)
        rows.append({"frame": rel, "max_abs_diff": [float(np.abs(u - v).max()) for u, v in zip(a, b)],
                     "max_abs_tflite": [float(np.abs(v).max()) for v in b],
                     "max_abs_diff_xnnpack_vs_reference": [float(np.abs(u - v).max()) for u, v in zip(xn, b)]})
        print(f"{rel}: max|onnx - tflite| per output {['%.2e' % d for d in rows[-1]['max_abs_diff']]} "
              f"(max|tflite| {['%.1f' % d for d in rows[-1]['max_abs_tflite']]}; XNNPACK vs reference kernels "
              f"{['%.2f' % d for d in rows[-1]['max_abs_diff_xnnpack_vs_reference']]})", flush=True)
    return rows


def layerwise_check(tflite: Path, onnx_path: Path, x: np.ndarray) -> dict:
    """Teacher-forced check of every emulated hybrid convolution.

    Runs TFLite (reference kernels, all tensors preserved) on ``x``; for each
    hybrid convolution of the ONNX graph, feeds the sub-graph from its input to
    its output TFLite's *own* input tensor and compares with TFLite's output.
    Returns ``{tensor name: max |onnx - tflite| / max |tflite|}``.
    """
    import onnx
    import onnxruntime as ort
    from ai_edge_litert.interpreter import Interpreter, OpResolverType

    it = Interpreter(model_path=str(tflite), num_threads=1, experimental_preserve_all_tensors=True,
                     experimental_op_resolver_type=OpResolverType.BUILTIN_WITHOUT_DEFAULT_DELEGATES)
    it.allocate_tensors()
    it.set_tensor(it.get_input_details()[0]["index"], x)
    it.invoke()
    names = {t["index"]: t["name"] for t in it.get_tensor_details()}
    producer_input = {names[o["outputs"][0]]: names[o["inputs"][0]] for o in it._get_ops_details()
                      if o["op_name"] == "CONV_2D"}
    model = onnx.load(str(onnx_path))
    ex = onnx.utils.Extractor(onnx.shape_inference.infer_shapes(model))
    out = {}
    for n in model.graph.node:
        if not (n.op_type == "Abs" and n.output[0].startswith("hybrid/") and n.output[0].endswith("/abs")):
            continue
        y = n.output[0][len("hybrid/"):-len("/abs")]
        sub = ex.extract_model([n.input[0]], [y])
        sess = ort.InferenceSession(sub.SerializeToString(), providers=["CPUExecutionProvider"])
        tin = it.get_tensor([i for i, v in names.items() if v == producer_input[y]][0])
        tout = it.get_tensor([i for i, v in names.items() if v == y][0])
        got = sess.run(None, {n.input[0]: np.ascontiguousarray(tin.transpose(0, 3, 1, 2))})[0].transpose(0, 2, 3, 1)
        out[y] = float(np.abs(got - tout).max() / max(float(np.abs(tout).max()), 1e-30))
    return out


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python baselines/convert_pydnet.py", description=__doc__.split("\n")[0])
    ap.add_argument("tflite", type=Path)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "confbench" / "models" / "pydnet++.onnx")
    ap.add_argument("--tf2onnx-python", default=sys.executable, help="a python with tf2onnx + tensorflow-cpu")
    ap.add_argument("--raw", type=Path, help="use this tf2onnx output instead of running tf2onnx")
    ap.add_argument("--verify", type=Path, metavar="DATA", help="shared data folder to verify on")
    ap.add_argument("--sidecar", type=Path, help="write the provenance JSON here")
    a = ap.parse_args(argv)
    n = convert_pydnet(a.tflite, a.out, a.tf2onnx_python, raw=a.raw)
    tf2onnx_version = None
    if a.raw is None:
        tf2onnx_version = subprocess.run([a.tf2onnx_python, "-c", "import tf2onnx; print(tf2onnx.__version__)"],
                                         capture_output=True, text=True).stdout.strip() or None
    print(f"wrote {a.out} ({a.out.stat().st_size / 1e6:.2f} MB, {n} hybrid convolutions emulated)")
    rows = verify(a.tflite, a.out, a.verify) if a.verify else []
    if a.sidecar:
        doc = {
            "name": "pydnet++",
            "file": a.out.name,
            "sha256": sha256(a.out),
            "source": {"file": "optimized_pydnet++.tflite", "sha256": sha256(a.tflite),
                       "project": "https://github.com/FilippoAleotti/mobilePydnet", "licence": "Apache-2.0"},
            "converted_with": {"tool": "tf2onnx", "version": tf2onnx_version, "opset": 17,
                               "then": "baselines/convert_pydnet.py: emulate_hybrid_convs (TFLite dynamic-range "
                                       "hybrid convolution arithmetic with ConvInteger)",
                               "hybrid_convolutions": n},
            "input": {"name": "im0", "shape": [1, INPUT_HW[0], INPUT_HW[1], 3], "layout": "NHWC",
                      "color": "RGB", "scale": "1/255", "resize": "bilinear to 640x448"},
            "outputs": "three (1, 448, 640, 1) depth-ordered maps, larger = farther (confbench uses the first, negated)",
            "verified_against": "ai_edge_litert Interpreter without the XNNPACK delegate (TFLite's built-in kernels)",
            "verification": rows,
        }
        a.sidecar.write_text(json.dumps(doc, indent=2) + "\n")
        print(f"wrote {a.sidecar}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
