"""Relative-depth providers: simulated prior, files, ONNX (tiny models built here), tflite extra, cache."""
import sys

import cv2
import numpy as np
import pytest
from scipy.stats import spearmanr

from confbench.errors import ConfigError, FormatError, InputError, MissingInputError, UnknownNameError
from confbench.frame import Frame
from confbench.reldepth import RelDepthProvider, make_reldepth
from confbench.reldepth.onnx_model import constrain_multiple, network_size


def _frame(fid="f1", dataset="toy"):
    return Frame(dataset=dataset, frame_id=fid, left_path=None, right_path=None)


@pytest.fixture(scope="module")
def scene():
    from confbench.datasets.sample import render_scene

    r = render_scene("sphere", seed=3, shape=(96, 128))
    gt = r["gt"].copy()
    gt[10:20, 30:50] = np.nan  # holes, as real GT has
    return r["left"], gt


# ------------------------------------------------------------------ simulated

def test_simulated_strength0_is_increasing_affine_of_gt(scene):
    left, gt = scene
    p = make_reldepth({"type": "simulated", "strength": 0.0, "seed": 1})
    r = p.provide(_frame(), left, gt)
    assert r.dtype == np.float32 and r.shape == gt.shape and np.isfinite(r).all()  # holes filled
    v = np.isfinite(gt)
    A = np.stack([gt[v], np.ones(v.sum())], axis=1).astype(np.float64)
    (a, b), *_ = np.linalg.lstsq(A, r[v].astype(np.float64), rcond=None)
    assert a > 0
    resid = r[v] - (a * gt[v] + b)
    assert np.abs(resid).max() < 1e-4 * np.abs(r[v]).max()
    assert not np.allclose(r[v], gt[v])  # a random affine map was applied


def test_simulated_spearman_falls_with_strength(scene):
    left, gt = scene
    v = np.isfinite(gt)
    rho = []
    for s in (0.0, 0.25, 0.5, 1.0, 2.0):
        r = make_reldepth({"type": "simulated", "strength": s}).provide(_frame(), left, gt)
        rho.append(spearmanr(r[v], gt[v])[0])
    assert rho[0] == pytest.approx(1.0, abs=1e-9)
    assert all(x > y for x, y in zip(rho, rho[1:])), rho
    assert rho[-1] < 0.97


def test_simulated_deterministic_per_seed_and_frame(scene):
    left, gt = scene
    p = make_reldepth("simulated")
    a = p.provide(_frame("f1"), left, gt)
    b = make_reldepth("simulated").provide(_frame("f1"), left, gt)
    c = p.provide(_frame("f2"), left, gt)
    d = make_reldepth({"type": "simulated", "seed": 9}).provide(_frame("f1"), left, gt)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c) and not np.array_equal(a, d)


def test_simulated_labels_and_missing_gt(scene):
    p = make_reldepth({"type": "simulated", "strength": 0.5})
    d = p.describe()
    assert p.simulated and d["simulated"] is True and "simulated" in p.name and "simulated" in d["label"]
    assert d["note"] == "relative depth simulated from ground truth"
    assert d["params"] == {"strength": 0.5, "seed": 0}
    with pytest.raises(MissingInputError, match="ground truth"):
        p.provide(_frame(), scene[0], None)
    with pytest.raises(ConfigError):
        make_reldepth({"type": "simulated", "strength": -1})


# ------------------------------------------------------------------ make_reldepth

def test_make_reldepth_specs(tmp_path):
    assert make_reldepth("none") is None and make_reldepth(None) is None
    assert make_reldepth({"type": "none"}) is None
    p = make_reldepth("simulated")
    assert make_reldepth(p) is p
    assert make_reldepth({"type": "simulated", "params": {"strength": 0.2}}).strength == 0.2
    assert make_reldepth(str(tmp_path)).kind == "files"
    with pytest.raises(UnknownNameError, match="simulated"):
        make_reldepth({"type": "simulatd"})
    with pytest.raises(ConfigError, match="bad parameters"):
        make_reldepth({"type": "simulated", "strenght": 1})
    with pytest.raises(ConfigError, match="neither a provider"):
        make_reldepth("no-such-thing")
    with pytest.raises(ConfigError, match="does not exist"):
        make_reldepth(str(tmp_path / "missing.onnx"))


# ------------------------------------------------------------------ files

def test_files_provider_orientation_and_formats(tmp_path):
    rng = np.random.default_rng(0)
    depth = rng.uniform(1.0, 5.0, (12, 16)).astype(np.float32)
    (tmp_path / "npy").mkdir()
    (tmp_path / "pfm").mkdir()
    (tmp_path / "png").mkdir()
    np.save(tmp_path / "npy" / "f1.npy", depth)
    from confbench.io.pfm import write_pfm

    write_pfm(tmp_path / "pfm" / "f1.pfm", depth)
    raw16 = (depth * 1000).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "png" / "f1.png"), raw16)
    img = np.zeros((12, 16, 3), np.uint8)
    fr = _frame("f1")
    for sub in ("npy", "pfm"):
        close = make_reldepth({"type": "files", "root": tmp_path / sub}).provide(fr, img)
        assert np.array_equal(close, depth)
        neg = make_reldepth({"type": "files", "root": tmp_path / sub, "orientation": "farther"}).provide(fr, img)
        assert np.array_equal(neg, -depth)
        inv = make_reldepth({"type": "files", "root": tmp_path / sub, "orientation": "farther",
                             "convert": "inverse"}).provide(fr, img)
        np.testing.assert_allclose(inv, 1.0 / depth, rtol=1e-6)
        # conversions reverse the order of a depth map
        assert spearmanr(neg.ravel(), depth.ravel())[0] == pytest.approx(-1.0)
    png = make_reldepth({"type": "files", "root": tmp_path / "png", "orientation": "farther"}).provide(fr, img)
    assert np.array_equal(png, -raw16.astype(np.float32))


def test_files_provider_errors(tmp_path):
    np.save(tmp_path / "f1.npy", np.ones((10, 10), np.float32))
    cv2.imwrite(str(tmp_path / "f2.png"), np.random.default_rng(0).integers(0, 255, (8, 8, 3), dtype=np.uint8))
    p = make_reldepth({"type": "files", "root": tmp_path})
    with pytest.raises(InputError, match=r"f1\.npy.*10x10.*expected 12x16"):
        p.provide(_frame("f1"), np.zeros((12, 16, 3), np.uint8))
    with pytest.raises(FormatError, match=r"f2\.png"):
        p.provide(_frame("f2"), np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(MissingInputError, match="f3"):
        p.provide(_frame("f3"), np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(ConfigError, match="orientation"):
        make_reldepth({"type": "files", "root": tmp_path, "orientation": "up"})
    with pytest.raises(ConfigError, match="does not exist"):
        make_reldepth({"type": "files", "root": tmp_path / "nope"})


def test_files_provider_pattern_and_dataset_subfolder(tmp_path):
    (tmp_path / "toy").mkdir()
    a = np.arange(20, dtype=np.float32).reshape(4, 5)
    np.save(tmp_path / "toy" / "f1.npy", a)
    np.save(tmp_path / "f1_depth.npy", 2 * a)
    img = np.zeros((4, 5, 3), np.uint8)
    assert np.array_equal(make_reldepth({"type": "files", "root": tmp_path}).provide(_frame(), img), a)
    p = make_reldepth({"type": "files", "root": tmp_path, "pattern": "{frame_id}_depth"})
    assert np.array_equal(p.provide(_frame(), img), 2 * a)


# ------------------------------------------------------------------ onnx

def _tiny_onnx(path, shape=(1, 3, "h", "w"), op="mean"):
    """A model whose output is the mean over the colour channels (1 x H x W)."""
    import onnx
    from onnx import TensorProto, helper

    x = helper.make_tensor_value_info("image", TensorProto.FLOAT, list(shape))
    y = helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, shape[2], shape[3]])
    axes = helper.make_tensor("axes", TensorProto.INT64, [1], [1])
    node = helper.make_node("ReduceMean", ["image", "axes"], ["depth"], keepdims=0)
    g = helper.make_graph([node], "tiny", [x], [y], initializer=[axes])
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 18)])
    m.ir_version = 8
    onnx.checker.check_model(m)
    onnx.save(m, str(path))
    return path


def test_network_size_rules():
    assert constrain_multiple(777, 14, 518) == 784  # 55.5 rounds to 56 (NumPy's round-half-even too)
    assert constrain_multiple(510, 14, 518) == 518  # rounding down below the bound rounds up instead
    assert network_size(375, 1242) == (518, 1722)
    assert network_size(100, 150) == (518, 784)
    assert network_size(480, 640, keep_aspect=False) == (518, 518)
    for h, w in [(375, 1242), (256, 352), (500, 741)]:
        H, W = network_size(h, w)
        assert H % 14 == 0 and W % 14 == 0 and min(H, W) >= 518


def test_onnx_resizes_and_restores_a_ramp(tmp_path):
    model = _tiny_onnx(tmp_path / "tiny.onnx")
    h, w = 30, 50
    ramp = np.tile(np.linspace(20, 230, w, dtype=np.float32), (h, 1))
    img = np.repeat(ramp[..., None], 3, axis=2).round().astype(np.uint8)
    p = make_reldepth({"type": "onnx", "model": str(model), "normalize": "unit", "threads": 1})
    assert p.target_size(h, w) == (518, 868)
    raw = p.run_network(img)
    assert raw.shape == (518, 868)
    r = p.provide(_frame(), img)
    assert r.shape == (h, w) and r.dtype == np.float32
    # a linear ramp survives bicubic down/up and bilinear resizing: interior equals the image / 255
    np.testing.assert_allclose(r[:, 2:-2], img[:, 2:-2, 0] / 255.0, atol=2e-3)
    far = make_reldepth({"type": "onnx", "model": str(model), "normalize": "unit", "orientation": "farther"})
    np.testing.assert_allclose(far.provide(_frame(), img), -r, atol=1e-7)


def test_onnx_imagenet_normalisation_and_fixed_size(tmp_path):
    model = _tiny_onnx(tmp_path / "fixed.onnx", shape=(1, 3, 28, 42))
    p = make_reldepth({"type": "onnx", "model": str(model)})
    assert p.target_size(375, 1242) == (28, 42)
    img = np.full((20, 30, 3), 100, np.uint8)
    raw = p.run_network(img)
    assert raw.shape == (28, 42)
    mean, std = np.array([0.485, 0.456, 0.406]), np.array([0.229, 0.224, 0.225])
    expected = np.mean((100 / 255.0 - mean) / std)
    np.testing.assert_allclose(raw, expected, atol=1e-5)
    np.testing.assert_allclose(p.provide(_frame(), img), expected, atol=1e-5)
    with pytest.raises(ConfigError, match="fixed at 28x42"):
        make_reldepth({"type": "onnx", "model": str(model), "size": [56, 84]}).target_size(20, 30)
    d = p.describe()
    assert d["simulated"] is False and len(d["model_sha256"]) == 64 and d["model"].endswith("fixed.onnx")


def test_onnx_output_shape_errors_and_pickle(tmp_path):
    import pickle

    model = _tiny_onnx(tmp_path / "tiny.onnx")
    p = make_reldepth({"type": "onnx", "model": str(model), "size": [28, 28]})
    p.provide(_frame(), np.zeros((10, 12, 3), np.uint8))
    q = pickle.loads(pickle.dumps(p))  # the session is dropped and rebuilt
    assert q._session is None and q.provide(_frame(), np.zeros((10, 12, 3), np.uint8)).shape == (10, 12)
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(FormatError, match="bad.onnx.*cannot be loaded"):
        make_reldepth({"type": "onnx", "model": str(bad)}).provide(_frame(), np.zeros((10, 12, 3), np.uint8))


# ------------------------------------------------------------------ cache

def test_cache_roundtrip_and_keying(tmp_path, monkeypatch):
    model = _tiny_onnx(tmp_path / "tiny.onnx")
    img = np.random.default_rng(1).integers(0, 255, (16, 20, 3), dtype=np.uint8)
    cache = tmp_path / "cache"
    p = make_reldepth({"type": "onnx", "model": str(model), "size": [28, 28], "name": "tiny net"})
    fr = _frame("a/b", dataset="toy")
    r1 = p.provide(fr, img, cache_dir=cache)
    path = p.cache_path(cache, fr)
    assert path.is_file() and path.parent.parent.parent == cache / p.cache_key()
    from confbench.naming import slug

    assert p.cache_key().startswith(slug("tiny net") + "-") and slug("tiny net") in ("tiny-net", "tiny_net")
    assert path.name == "b.npy"
    monkeypatch.setattr(type(p), "compute", lambda *a: (_ for _ in ()).throw(AssertionError("recomputed")))
    assert np.array_equal(p.provide(fr, img, cache_dir=cache), r1)  # read back, not recomputed
    monkeypatch.undo()
    q = make_reldepth({"type": "onnx", "model": str(model), "size": [56, 56], "name": "tiny net"})
    assert q.cache_key() != p.cache_key()
    assert not list(cache.rglob("*.tmp"))


def test_provider_shape_check():
    class Wrong(RelDepthProvider):
        kind, name = "wrong", "wrong"

        def compute(self, frame, left, gt):
            return np.zeros((3, 3))

    with pytest.raises(InputError, match="expected \\(4, 5\\)"):
        Wrong().provide(_frame(), np.zeros((4, 5, 3), np.uint8))


# ------------------------------------------------------------------ tflite extra

def test_tflite_missing_extra_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ai_edge_litert", None)
    monkeypatch.setitem(sys.modules, "ai_edge_litert.interpreter", None)
    f = tmp_path / "m.tflite"
    f.write_bytes(b"x")
    with pytest.raises(ConfigError, match=r"pip install confbench\[tflite\]"):
        make_reldepth({"type": "tflite", "model": str(f)})


def test_model_type_dispatches_by_registry_or_suffix(tmp_path):
    model = _tiny_onnx(tmp_path / "tiny.onnx")
    p = make_reldepth({"type": "model", "model": str(model), "size": [28, 28]})
    assert p.kind == "onnx" and p.provide(_frame(), np.zeros((5, 6, 3), np.uint8)).shape == (5, 6)
    assert make_reldepth({"type": "model", "model": str(tmp_path)}).kind == "files"
    with pytest.raises(ConfigError, match="bad parameters"):
        make_reldepth("onnx")  # a type name without its model
