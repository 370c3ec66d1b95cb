"""The ONNX baselines ccnn / lgc / otb at runtime (onnxruntime only, no torch)."""
import hashlib
import json

import numpy as np
import pytest

from confbench.errors import ConfigError, FormatError, MissingInputError
from confbench.frame import Inputs
from confbench.methods import get_method
from confbench.methods import onnx_models as om

from conftest import need_shared

NAMES = ("ccnn", "lgc", "otb")


def _inputs(h, w, seed=0, nan_frac=0.0):
    rng = np.random.default_rng(seed)
    d = (rng.random((h, w)) * 40 + 5).astype(np.float32)
    if nan_frac:
        d[rng.random((h, w)) < nan_frac] = np.nan
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    return Inputs(disparity=d, left_image=img)


def _m(name, **kw):
    kw.setdefault("threads", 1)
    return get_method(name, **kw)


# ---------------------------------------------------------------- shipped files
@pytest.mark.parametrize("name", NAMES)
def test_shipped_model_and_sidecar(name):
    p = om.default_model_path(name)
    assert p.is_file(), f"{p} not shipped"
    side = json.loads(p.with_suffix(".json").read_text())
    assert side["sha256"] == hashlib.sha256(p.read_bytes()).hexdigest()
    assert p.stat().st_size < 40e6
    for k in ("trained_on", "input_disparity", "iterations", "normalisation", "pad", "multiple",
              "radius", "deviations", "final_training_loss"):
        assert k in side, k
    assert not any(f.startswith("kitti") or "MiddEval3" in f for f in side["trained_on"])
    info = _m(name).describe()
    assert info["model_sha256"] == side["sha256"] and info["model_provenance"]["name"] == name
    assert info["family"] == "learned-onnx" and info["higher_is_better"] is True


def test_needs():
    assert _m("ccnn").needs == {"disparity"}
    assert _m("otb").needs == {"disparity"}
    assert _m("lgc").needs == {"disparity", "left_image"}
    with pytest.raises(MissingInputError):
        _m("lgc")(Inputs(disparity=np.ones((32, 32), np.float32)))


# ---------------------------------------------------------------- shapes, orientation
@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("shape", [(37, 53), (64, 80)])
def test_shape_range_dtype(name, shape):
    c = _m(name)(_inputs(*shape))
    assert c.shape == shape and c.dtype == np.float32
    assert np.isfinite(c).all() and (c >= 0).all() and (c <= 1).all()


@pytest.mark.parametrize("name", NAMES)
def test_orientation_local_perturbation(name):
    """A change at (y, x) must change the output around (y, x), not at a transposed place."""
    inp = _inputs(96, 128, seed=1)
    base = _m(name)(inp)
    y, x = 30, 90
    d2 = inp.disparity.copy()
    d2[y - 1:y + 2, x - 1:x + 2] += 30
    diff = np.abs(_m(name)(Inputs(disparity=d2, left_image=inp.left_image)) - base)
    assert diff.max() > 0
    ys, xs = np.nonzero(diff > 0)
    if name == "ccnn":  # exact 9x9 support: only pixels within radius 4 + 1 can change
        assert ys.min() >= y - 5 and ys.max() <= y + 5 and xs.min() >= x - 5 and xs.max() <= x + 5
    else:
        cy, cx = np.unravel_index(np.argmax(diff), diff.shape)
        assert abs(cy - y) <= 16 and abs(cx - x) <= 16


@pytest.mark.parametrize("name", NAMES)
def test_nan_is_zero_fill(name):
    inp = _inputs(48, 64, seed=2, nan_frac=0.2)
    filled = Inputs(disparity=np.nan_to_num(inp.disparity, nan=0.0), left_image=inp.left_image)
    np.testing.assert_array_equal(_m(name)(inp), _m(name)(filled))


# ---------------------------------------------------------------- tiling
@pytest.mark.parametrize("name,shape,tile", [("ccnn", (70, 101), 24), ("otb", (180, 300), 288),
                                             ("lgc", (48, 260), 288)])
def test_tiled_equals_untiled(name, shape, tile):
    inp = _inputs(*shape, seed=3, nan_frac=0.05)
    full = _m(name)(inp)
    tiled = _m(name, tile=tile)(inp)
    np.testing.assert_allclose(tiled, full, atol=1e-5, rtol=0)


@pytest.mark.parametrize("name", ["ccnn", "ccnn-int8"])
def test_ccnn_auto_tiling_equals_one_window(name):
    """CCNN's default tiles a frame above 384x384 px (for speed: the tiles reuse one arena); its
    valid convolutions see the same pixels per output, so the tiles give the one window's floats."""
    inp = _inputs(400, 520, seed=5, nan_frac=0.05)
    spec = om._spec("ccnn", om.default_model_path(name))
    assert 400 * 520 > spec["auto_tile_pixels"] and spec["auto_tile"] < 520
    auto = _m(name)(inp)
    one = _m(name, tile=None)(inp)
    np.testing.assert_allclose(auto, one, atol=1e-6, rtol=0)


def test_release_options_go_to_the_last_window_only():
    """run_model gives ``release`` (the arena shrink) to the last window's run only, and to the one
    window of an untiled call."""
    class Rec:
        def __init__(self):
            self.calls = []

        def get_inputs(self):
            return [type("I", (), {"name": "disparity"})()]

        def run(self, outputs, feed, run_options=None):
            self.calls.append(run_options)
            return [feed["disparity"][:, :1]]

    spec = dict(inputs=["disparity"], normalisation="raw", pad=0, multiple=1, radius=4)
    x = np.zeros((1, 50, 70), np.float32)
    for tile, n in ((None, 1), (24, 4 * 5)):  # 24-px tiles, 16-px cores over 50 x 70
        rec, token = Rec(), object()
        om.run_model(rec, x, spec, tile=tile, release=token)
        assert len(rec.calls) == n and rec.calls[-1] is token and all(c is None for c in rec.calls[:-1])


def test_tile_too_small():
    with pytest.raises(ConfigError):
        _m("otb", tile=100)(_inputs(200, 240))


# ---------------------------------------------------------------- CCNN vs brute force
def _conv_valid(x, w, b):
    """Brute-force cross-correlation: x (C,H,W), w (O,C,kh,kw) -> (O,H-kh+1,W-kw+1)."""
    O, C, kh, kw = w.shape
    H, W = x.shape[1] - kh + 1, x.shape[2] - kw + 1
    out = np.zeros((O, H, W), np.float64)
    for i in range(kh):
        for j in range(kw):
            out += np.einsum("oc,chw->ohw", w[:, :, i, j], x[:, i:i + H, j:j + W])
    return out + b[:, None, None]


def test_ccnn_matches_numpy_reference():
    """The runtime (pad 4 + ONNX) equals a numpy CCNN built from the ONNX initializers."""
    import onnx  # the dev extra: never a skip
    from onnx import numpy_helper

    model = onnx.load(str(om.default_model_path("ccnn")))
    inits = {i.name: numpy_helper.to_array(i).astype(np.float64) for i in model.graph.initializer}
    convs = [n for n in model.graph.node if n.op_type == "Conv"]
    assert len(convs) == 7
    inp = _inputs(21, 26, seed=4, nan_frac=0.1)
    scale = [n for n in model.graph.node if n.op_type in ("Mul", "Div")]
    x = np.pad(np.nan_to_num(inp.disparity, nan=0.0).astype(np.float64), 4)[None] / 255.0
    assert scale, "the shipped CCNN normalises inside its graph (x / 255)"
    for k, n in enumerate(convs):
        x = _conv_valid(x, inits[n.input[1]], inits[n.input[2]])
        if k < 6:
            x = np.maximum(x, 0)
    ref = 1 / (1 + np.exp(-x[0]))
    np.testing.assert_allclose(_m("ccnn")(inp), ref, atol=2e-6)


# ---------------------------------------------------------------- params, sessions, generic onnx
def test_session_cache_and_errors(tmp_path):
    p = om.default_model_path("ccnn")
    assert om.get_session(p, 1) is om.get_session(p, 1)
    with pytest.raises(FormatError, match="not found"):
        _m("ccnn", model=tmp_path / "nope.onnx")(_inputs(20, 20))
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not an onnx file")
    with pytest.raises(FormatError, match="bad.onnx"):
        _m("ccnn", model=bad)(_inputs(20, 20))
    with pytest.raises(ConfigError):
        _m("ccnn", normalisation="bogus")(_inputs(20, 20))
    import onnxruntime as ort

    if "CUDAExecutionProvider" in ort.get_available_providers():
        assert om.resolve_providers("cuda") == ["CUDAExecutionProvider", "CPUExecutionProvider"]
    else:  # asking for a provider that is not there is an error, not a silent CPU fallback
        with pytest.raises(ConfigError, match="CUDAExecutionProvider.*not available"):
            om.resolve_providers("cuda")
    assert om.resolve_providers(None) == ["CPUExecutionProvider"]


def test_user_model_and_generic_onnx(tmp_path):
    import shutil

    user = tmp_path / "mine.onnx"
    shutil.copy(om.default_model_path("ccnn"), user)  # no sidecar: ccnn's defaults apply
    inp = _inputs(40, 50, seed=5)
    ref = _m("ccnn")(inp)
    np.testing.assert_array_equal(_m("ccnn", model=str(user))(inp), ref)
    d = _m("ccnn", model=str(user)).describe()
    assert d["model_path"] == str(user) and d["model_sha256"] == hashlib.sha256(user.read_bytes()).hexdigest()
    g = get_method("onnx", model=str(user), pad=4, input_names=["disparity"], threads=1)
    np.testing.assert_array_equal(g(inp), ref)
    # normalisation applies before the graph: div255 of 255*d equals raw d
    scaled = Inputs(disparity=inp.disparity * 255)
    np.testing.assert_allclose(_m("ccnn", normalisation="div255")(scaled), ref, atol=1e-6)


# ---------------------------------------------------------------- better than random
def _auc(err, conf):
    """Density-EPE AUC by a plain sort: mean error of the most confident k/20 share, k=1..20."""
    order = np.argsort(-conf, kind="stable")
    cs = np.cumsum(err[order].astype(np.float64))
    ks = (np.arange(1, 21) * len(err)) // 20
    curve = cs[ks - 1] / ks
    return float((curve[1:] + curve[:-1]).sum() / 2 / 20)  # trapezoid, dx = 1/20


def _sgbm(left, right, ndisp):
    from confbench.inputs.matchers import compute_matcher  # a broken import fails the test

    return compute_matcher("sgbm", left, right, ndisp, with_right=False, with_stack=False).disparity


def _check_better_than_random(scenes):
    rng = np.random.default_rng(0)
    for name in NAMES:
        errs, confs = [], []
        for left, right, gt, disp in scenes:
            c = _m(name, threads=2)(Inputs(disparity=disp, left_image=left))
            v = np.isfinite(gt) & (gt > 0) & np.isfinite(disp)
            errs.append(np.abs(disp - gt)[v])
            confs.append(c[v])
        e, c = np.concatenate(errs), np.concatenate(confs)
        a, r = _auc(e, c), _auc(e, rng.random(e.size))
        assert a < r, f"{name}: AUC {a:.4f} not below random {r:.4f}"
        print(f"{name}: AUC {a:.4f} random {r:.4f} optimal {_auc(e, -e):.4f}")


def test_better_than_random_on_generated_scenes():
    from confbench.datasets.sample import render_scene  # a broken import fails, no fallback data

    scenes = []
    for kind in ("boxes", "planes", "sphere"):
        s = render_scene(kind, seed=7, shape=(160, 224))
        left, right, gt, nd = s["left"], s["right"], s["gt"], s["ndisp"]
        scenes.append((left, right, gt, _sgbm(left, right, nd)))
    _check_better_than_random(scenes)


def test_better_than_random_on_kitti2015_000046():
    import cv2

    root = need_shared("kitti2015", "training")
    rd = lambda p: cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    left = rd(root / "image_2/000046_10.png")[:, :, ::-1].copy()
    right = rd(root / "image_3/000046_10.png")[:, :, ::-1].copy()
    gt = rd(root / "disp_occ_0/000046_10.png").astype(np.float32) / 256
    gt[gt <= 0] = np.nan
    # the whole frame (a crop would be faster, but on the road-only bottom crop SGBM is so good
    # that the shipped CCNN is no better than random there: measured, see baselines/README.md)
    _check_better_than_random([(left, None, gt, _sgbm(left, right, None))])
