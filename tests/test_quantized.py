"""int8 variants of the ONNX baselines (baselines/quantize.py): registered, current, close to fp32."""
import json

import numpy as np
import pytest

from confbench.checksum import sha256_file
from confbench.frame import Inputs
from confbench.methods import get_method
from confbench.methods import onnx_models as om

NAMES = ("ccnn", "lgc", "otb")


def _inputs(h=64, w=96, seed=0):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w]
    d = (20 + 10 * np.sin(x / 9.0) + 5 * (y > h // 2) + rng.normal(scale=0.5, size=(h, w))).astype(np.float32)
    d[rng.random((h, w)) < 0.05] = np.nan
    img = np.clip(np.stack([x * 2, y * 3, (x + y)], -1) % 256, 0, 255).astype(np.uint8)
    return Inputs(disparity=d, left_image=img)


@pytest.mark.parametrize("name", NAMES)
def test_int8_model_is_shipped_and_current(name):
    q = om.default_model_path(f"{name}-int8")
    assert q.is_file(), f"{q} missing: run python -m baselines.quantize {name}"
    assert q.stat().st_size < 50e6
    side = json.loads(q.with_suffix(".json").read_text())
    assert side["sha256"] == sha256_file(q)
    assert side["quantized_from_sha256"] == sha256_file(om.default_model_path(name)), (
        f"{q.name} was quantised from another {name}.onnx: re-run python -m baselines.quantize {name}")
    assert "QuantizeLinear" in q.read_bytes().decode("latin-1")  # really quantised (QDQ graph)


@pytest.mark.parametrize("name", NAMES)
def test_int8_output_close_to_fp32(name):
    """Same conventions (padding, multiple, inputs) and nearly the same confidences."""
    inp = _inputs()
    a = get_method(name, threads=1)(inp)
    b = get_method(f"{name}-int8", threads=1)(inp)
    assert b.shape == a.shape and b.dtype == np.float32
    assert np.isfinite(b).all() and (b >= 0).all() and (b <= 1).all()
    assert np.mean(np.abs(a - b)) < 0.05
    assert np.corrcoef(a.ravel(), b.ravel())[0, 1] > 0.95


def test_int8_registration_mirrors_fp32():
    for name in NAMES:
        r8 = get_method(f"{name}-int8").record
        r = get_method(name).record
        assert r8.needs == r.needs and r8.family == r.family == "learned-onnx"
        assert "int8" in r8.description


@pytest.mark.parametrize("name", NAMES)
def test_int8_kernels_do_not_saturate(name):
    """The default integer kernels give what onnxruntime's exact u8 x u8 path gives
    (``session.x64quantprecision=1``; on VNNI CPUs both are exact). Fails where the u8 x s8
    kernels of a CPU without VNNI saturate their 16-bit pair sums (``vpmaddubsw``): lgc-int8 with
    8-bit weights differed by 0.025 on average on such a host (baselines/README.md)."""
    import onnxruntime as ort

    path = om.default_model_path(f"{name}-int8")
    spec = om._spec(name, path)
    x = om._prepare(_inputs(), spec, name)
    p = int(spec["pad"])
    x = np.pad(x, ((0, 0), (p, p), (p, p))) if p else x
    outs = []
    for exact in ("0", "1"):
        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        so.add_session_config_entry("session.x64quantprecision", exact)
        s = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        outs.append(s.run(None, om._split_planes(x, spec, s))[0])
    assert np.mean(np.abs(outs[0] - outs[1])) < 5e-3
