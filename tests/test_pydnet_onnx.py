"""PyDNet++ as ONNX: the TFLite hybrid-convolution emulation, the conversion, ``auto`` picking it.

* the emulation against an independent NumPy re-implementation of TFLite's dynamic-range
  ("hybrid") convolution, written from its description (no TensorFlow, no shared data);
* the real conversion (needs a Python with tf2onnx + tensorflow named by ``$CONFBENCH_TF_PYTHON``,
  ai-edge-litert and ../shared; SKIPS in CI, on purpose: tensorflow + tf2onnx (~600 MB) are not
  installed by .ci/run, and PyDNet++'s weights are for research use only, so neither the converted
  model nor any output computed from those weights may be committed as a golden): every hybrid convolution fed TFLite's own input
  reproduces TFLite's output exactly, and the whole network stays within TFLite's
  own one-ulp input sensitivity, which the plain tf2onnx graph does not;
* ``best_offline_provider`` choosing ``pydnet++-onnx`` from the model cache (tiny stand-in model).
"""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import SHARED_DATA, SHARED_MODELS, need_shared
from confbench.frame import Frame

TFLITE = SHARED_MODELS / "pydnet++" / "optimized_pydnet++.tflite"


# ------------------------------------------------------------------ emulation (no TF, no shared data)
def _tf2onnx_like_graph(w_int8, w_scale, bias, strides, pads):
    """X -> Conv(X, DequantizeLinear(W int8), B): what tf2onnx writes for a hybrid TFLite CONV_2D."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    inits = [numpy_helper.from_array(w_int8, "w"), numpy_helper.from_array(np.float32(w_scale), "ws"),
             numpy_helper.from_array(np.int8(0), "wz"), numpy_helper.from_array(bias.astype(np.float32), "b")]
    nodes = [helper.make_node("DequantizeLinear", ["w", "ws", "wz"], ["wdq"]),
             helper.make_node("Conv", ["x", "wdq", "b"], ["y"], strides=strides, pads=pads,
                              kernel_shape=list(w_int8.shape[2:]))]
    g = helper.make_graph(nodes, "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, w_int8.shape[1], None, None])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, w_int8.shape[0], None, None])], inits)
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    onnx.checker.check_model(m)
    return m


def _hybrid_conv_reference(x, w_int8, w_scale, bias, stride, pads):
    """TFLite's hybrid conv from its description: symmetric per-batch int8 input, std::round, int accumulation."""
    x = x.astype(np.float32)
    rng = np.float32(np.abs(x).max())
    if rng == 0:
        q = np.zeros(x.shape, np.int64)
        sx = np.float32(1.0)
    else:
        v = x * (np.float32(127.0) / rng)                          # float32, as TFLite
        r = np.floor(np.abs(v).astype(np.float64) + 0.5)           # half away from zero, exact in float64
        q = np.clip(np.sign(v) * r, -127, 127).astype(np.int64)
        sx = rng / np.float32(127.0)
    t, l, b_, r_ = pads[0], pads[1], pads[2], pads[3]
    qp = np.pad(q[0], ((0, 0), (t, b_), (l, r_)))
    O, C, kh, kw = w_int8.shape
    H = (qp.shape[1] - kh) // stride + 1
    W = (qp.shape[2] - kw) // stride + 1
    acc = np.zeros((O, H, W), np.int64)
    for dy in range(kh):  # loop over the kernel taps, not pixels
        for dx in range(kw):
            patch = qp[:, dy:dy + stride * H:stride, dx:dx + stride * W:stride]
            acc += np.einsum("chw,oc->ohw", patch, w_int8[:, :, dy, dx].astype(np.int64))
    return (acc.astype(np.float32) * (sx * np.float32(w_scale)) + bias.astype(np.float32)[:, None, None])[None]


@pytest.mark.parametrize("integer_conv", [False, True])
@pytest.mark.parametrize("stride,pads", [(1, [1, 1, 1, 1]), (2, [0, 0, 1, 1])])
def test_emulation_equals_reference_hybrid_conv(stride, pads, integer_conv):
    import onnxruntime as ort

    from confbench.models.pydnet_convert import emulate_hybrid_convs

    rng = np.random.default_rng(3)
    w = rng.integers(-127, 128, (6, 4, 3, 3)).astype(np.int8)
    bias = rng.normal(size=6).astype(np.float32)
    m = _tf2onnx_like_graph(w, 0.0123, bias, [stride, stride], pads)
    assert emulate_hybrid_convs(m, integer_conv=integer_conv) == 1
    assert not any(n.op_type == "DequantizeLinear" for n in m.graph.node)
    s = ort.InferenceSession(m.SerializeToString(), providers=["CPUExecutionProvider"])
    # exact ties: with max|x| = 127 the scale is 1, so x = k + 0.5 must round away from zero (2.5 -> 3, not 2)
    x = rng.normal(scale=20, size=(1, 4, 9, 11)).astype(np.float32)
    x[0, 0, 0, :6] = [2.5, -2.5, 0.5, -0.5, 126.5, -127.0]
    for xi in (x, x * np.float32(0.37), np.zeros_like(x)):
        got = s.run(None, {"x": xi})[0]
        want = _hybrid_conv_reference(xi, w, 0.0123, bias, stride, pads)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-5 * max(1.0, float(np.abs(want).max())))
    # the tie rule is what the test checks: half-to-even rounding would give another output
    v = np.float32(2.5)
    assert np.floor(abs(v) + 0.5) == 3 and np.round(v) == 2


def test_emulation_refuses_per_channel_scales():
    from confbench.models.pydnet_convert import emulate_hybrid_convs
    from onnx import numpy_helper

    w = np.ones((2, 1, 3, 3), np.int8)
    m = _tf2onnx_like_graph(w, 0.5, np.zeros(2, np.float32), [1, 1], [1, 1, 1, 1])
    for i, t in enumerate(m.graph.initializer):
        if t.name == "ws":
            m.graph.initializer[i].CopyFrom(numpy_helper.from_array(np.float32([0.5, 0.25]), "ws"))
    with pytest.raises(ValueError, match="one scale"):
        emulate_hybrid_convs(m)


# ------------------------------------------------------------------ auto picks pydnet++-onnx
def _tiny_nhwc_model(path: Path):
    """A stand-in with PyDNet++'s interface: (1, 448, 640, 3) -> (1, 448, 640, 1) = sum of channels."""
    import onnx
    from onnx import TensorProto, helper

    g = helper.make_graph([helper.make_node("ReduceSum", ["im0", "ax"], ["out"], keepdims=1)], "tiny",
                          [helper.make_tensor_value_info("im0", TensorProto.FLOAT, [1, 448, 640, 3])],
                          [helper.make_tensor_value_info("out", TensorProto.FLOAT, [1, 448, 640, 1])],
                          [helper.make_tensor("ax", TensorProto.INT64, [1], [3])])
    onnx.save(helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)]), str(path))


def test_auto_prefers_pydnet_onnx_and_applies_its_conventions(tmp_path, monkeypatch):
    import cv2

    from confbench.reldepth import best_offline_provider, make_reldepth

    monkeypatch.setenv("CONFBENCH_MODELS", str(tmp_path))
    monkeypatch.delenv("CONFBENCH_RELDEPTH_MODEL", raising=False)
    assert best_offline_provider()["type"] == "simulated"
    _tiny_nhwc_model(tmp_path / "pydnet++.onnx")
    spec = best_offline_provider()
    assert spec["type"] == "onnx" and spec["model"] == "pydnet++-onnx"
    assert "real monocular network" in spec["why"] and str(tmp_path) not in spec["why"]
    p = make_reldepth(spec)
    d = p.describe()
    assert d["simulated"] is False and d["params"]["orientation"] == "farther"
    assert d["params"]["interpolation"] == "bilinear" and d["params"]["scale"] == 255.0
    assert str(tmp_path) not in d["model"] and "research purposes only" in d["licence"]
    left = np.random.default_rng(1).integers(0, 256, (50, 70, 3), dtype=np.uint8)
    r = p.provide(Frame("toy", "a", None, None), left)
    # independent: RGB/255 resized bilinearly to 640x448, channel sum, resized back, negated (farther)
    net = cv2.resize(left.astype(np.float32), (640, 448), interpolation=cv2.INTER_LINEAR) / np.float32(255)
    want = -cv2.resize(net.sum(-1), (70, 50), interpolation=cv2.INTER_LINEAR)
    np.testing.assert_allclose(r, want, atol=1e-4)


def test_unconverted_entry_says_how_to_create(tmp_path, monkeypatch):
    from confbench.errors import ConfigError
    from confbench.reldepth import fetch_model, resolve_model

    monkeypatch.setenv("CONFBENCH_MODELS", str(tmp_path))
    with pytest.raises(ConfigError, match="confbench models convert pydnet\\+\\+"):
        resolve_model("pydnet++-onnx")
    with pytest.raises(ConfigError, match="not downloadable"):
        fetch_model("pydnet++-onnx")


# ------------------------------------------------------------------ the real conversion
def _tf2onnx_python():
    env = os.environ.get("CONFBENCH_TF_PYTHON")
    for c in ([env] if env else [sys.executable]):
        if c and Path(c).exists() and subprocess.run([c, "-c", "import tf2onnx"], capture_output=True,
                                                     env={**os.environ, "TF_CPP_MIN_LOG_LEVEL": "3"}).returncode == 0:
            return c
    pytest.skip("licence + unavailable runtime: PyDNet++'s weights are research-use only (mobilePydnet README), so "
                "no golden converted from them can be committed, and tensorflow + tf2onnx (~600 MB) are not installed "
                "by .ci/run; set CONFBENCH_TF_PYTHON to a Python with both to run the conversion checks")


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    import ai_edge_litert.interpreter  # noqa: F401  (the dev extra: a missing one fails, never skips)
    if not TFLITE.is_file():
        pytest.skip(f"shared model not available: {TFLITE}")
    need_shared("kitti2015", "training")
    from confbench.models.pydnet_convert import convert_pydnet, run_tf2onnx

    d = tmp_path_factory.mktemp("pydnet")
    run_tf2onnx(TFLITE, d / "raw.onnx", _tf2onnx_python())
    n = convert_pydnet(TFLITE, d / "pydnet++.onnx", None, raw=d / "raw.onnx")
    assert n == 35
    return d / "raw.onnx", d / "pydnet++.onnx"


FRAMES = ["kitti2015/training/image_2/000046_10.png", "middlebury/MiddEval3/trainingQ/Motorcycle/im0.png"]


@pytest.mark.parametrize("frame", FRAMES)
def test_every_hybrid_conv_equals_tflite_layer_by_layer(converted, frame):
    from baselines.convert_pydnet import layerwise_check, load_rgb_input

    if not (SHARED_DATA / frame).is_file():
        pytest.skip(f"shared frame not available: {frame}")
    rel = layerwise_check(TFLITE, converted[1], load_rgb_input(SHARED_DATA / frame))
    assert len(rel) == 35
    # exactly, as the README says (measured: 0 on all 35 with tensorflow 2.21 / tf2onnx 1.17 /
    # ai-edge-litert 2.4.1), not within some tolerance
    assert max(rel.values()) == 0, sorted(rel.items(), key=lambda kv: -kv[1])[:3]


def test_whole_network_within_tflite_own_one_ulp_sensitivity(converted):
    from baselines.convert_pydnet import load_rgb_input, onnx_outputs, tflite_outputs

    x = load_rgb_input(SHARED_DATA / FRAMES[0])
    ref = tflite_outputs(TFLITE, x)[0]
    self_diff = np.abs(tflite_outputs(TFLITE, np.nextafter(x, np.float32(2)))[0] - ref).mean()
    ours = np.abs(onnx_outputs(converted[1], x)[0] - ref).mean()
    plain = np.abs(onnx_outputs(converted[0], x)[0] - ref).mean()
    print(f"mean |diff| vs TFLite on KITTI 000046: ours {ours:.3f}, TFLite(x + 1 ulp) {self_diff:.3f}, "
          f"plain tf2onnx {plain:.3f}")
    assert 0 < self_diff  # TFLite itself is not continuous at this scale
    assert ours <= 1.5 * self_diff
    assert plain > 1.5 * self_diff  # the bound is tight enough to reject the unemulated graph


def test_convert_command_errors(tmp_path):
    from confbench.errors import ConfigError
    from confbench.models.convert import convert_model

    with pytest.raises(ConfigError, match="--tflite FILE"):
        convert_model("pydnet++", out_dir=tmp_path)
    with pytest.raises(ConfigError, match="not found"):
        convert_model("pydnet++", tflite=tmp_path / "none.tflite", out_dir=tmp_path)
    (tmp_path / "x.tflite").write_bytes(b"not a model")
    with pytest.raises(ConfigError, match="tf2onnx failed.*--tf2onnx-python"):
        convert_model("pydnet++", tflite=tmp_path / "x.tflite", tf2onnx_python=sys.executable, out_dir=tmp_path)
    with pytest.raises(ConfigError, match="unknown model 'nope'"):
        convert_model("nope")
