"""Built-in matchers (SGBM / BM): accuracy on a real pair, stack scale, left-right consistency, cache."""
import dataclasses
import json

import cv2
import numpy as np
import pytest

from confbench.errors import ConfigError, InputError, UnknownNameError
from confbench.frame import Frame
from confbench.inputs.base import InputMaps, make_input
from confbench.inputs.matchers import (STACK_FACTORS, compute_matcher, resolve_params, round_up16,
                                       upsample_disparity)


@pytest.fixture(scope="module")
def motorcycle():
    """skimage's Middlebury 2014 Motorcycle (quarter size): GT disparity with +inf = unknown."""
    import skimage.data as skd  # a declared dependency: never a skip

    left, right, gt = skd.stereo_motorcycle()
    gt = np.where(np.isfinite(gt), gt, np.nan).astype(np.float32)
    return left, right, gt


@pytest.fixture(scope="module")
def moto_sgbm(motorcycle):
    left, right, _ = motorcycle
    return compute_matcher("sgbm", left, right, ndisp=64)


def _shifted_pair(d=16, h=96, w=384, seed=0):
    """A textured pair with constant disparity ``d``: left[x] = right[x - d]."""
    rng = np.random.default_rng(seed)
    t = rng.random((h, w + d)).astype(np.float32)
    t = cv2.GaussianBlur(t, (0, 0), 1.5)
    t = (t - t.min()) / (t.max() - t.min()) * 255
    t = np.repeat(t[..., None], 3, axis=2).astype(np.uint8)
    return np.ascontiguousarray(t[:, :w]), np.ascontiguousarray(t[:, d:d + w])


def _epe(d, gt):
    v = np.isfinite(d) & np.isfinite(gt)
    return float(np.abs(d[v] - gt[v]).mean()), float(v.sum() / np.isfinite(gt).sum())


def test_param_rules():
    assert round_up16(70) == 80 and round_up16(64) == 64 and round_up16(1) == 16
    assert resolve_params("sgbm", 1242)["num_disparities"] == 256  # KITTI width / 5 -> 248.4 -> 256
    assert resolve_params("sgbm", 741, ndisp=70)["num_disparities"] == 80
    assert resolve_params("sgbm", 100, ndisp=400)["num_disparities"] == 96  # capped below the width
    p = resolve_params("sgbm", 640, params={"block_size": 7})
    assert p["p1"] == 8 * 3 * 49 and p["p2"] == 32 * 3 * 49
    with pytest.raises(ConfigError, match="unknown parameter"):
        resolve_params("sgbm", 640, params={"blocksize": 7})
    with pytest.raises(ConfigError, match="odd"):
        resolve_params("bm", 640, params={"block_size": 8})
    with pytest.raises(ConfigError, match="multiple of 16"):
        resolve_params("sgbm", 640, params={"num_disparities": 40})
    with pytest.raises(UnknownNameError):
        resolve_params("sgmb", 640)


@pytest.mark.parametrize("name", ["sgbm", "bm"])
def test_constant_shift_exact(name):
    """Brute-force truth: a pure shift of 16 px is found at every level of the stack."""
    d = 16
    left, right = _shifted_pair(d, h=192)
    m = compute_matcher(name, left, right, ndisp=32)
    assert m.disparity.dtype == np.float32 and m.disparity.shape == left.shape[:2]
    assert m.stack.shape == (4,) + left.shape[:2] and m.stack.dtype == np.float32
    # the left band of width num_disparities has no match: NaN, never 0 or negative
    assert np.isnan(m.disparity[:, :32]).all()
    assert not (m.disparity <= 0).any()
    inner = np.s_[8:-8, 136:-8]  # level 3 searches 16 px at 1/8 size: a 128-px invalid band
    for k, f in enumerate(STACK_FACTORS):
        lvl = m.stack[k][inner]
        v = np.isfinite(lvl)
        # BM's 15-px block covers little of the 24-row 1/8 level (measured 1, .91, .71, .29)
        assert v.mean() > (0.8 if name == "sgbm" else [0.8, 0.6, 0.4, 0.15][k]), (k, v.mean())
        # median in full-resolution pixels (a level not rescaled by f would give d / f)
        assert abs(np.median(lvl[v]) - d) < 0.25 * max(1, f / 2), (k, np.median(lvl[v]))
    v = np.isfinite(m.disparity[inner])
    assert np.abs(m.disparity[inner][v] - d).max() <= 1.0
    # right view: right[x] matches left[x + d]; the right band of width d has no match
    r = m.right_disparity[8:-8, 8:-136]
    vr = np.isfinite(r)
    assert vr.mean() > 0.8 and np.abs(np.median(r[vr]) - d) < 0.25


def test_sgbm_accuracy_on_motorcycle(motorcycle, moto_sgbm):
    left, right, gt = motorcycle
    epe, cov = _epe(moto_sgbm.disparity, gt)
    # measured: EPE 1.05 px, coverage 0.87 (ndisp 64); default width rule: 1.03 / 0.75
    assert 0.3 < epe < 1.6 and cov > 0.7, (epe, cov)
    epe2, cov2 = _epe(compute_matcher("sgbm", left, right, with_right=False, with_stack=False).disparity, gt)
    assert epe2 < 1.6 and cov2 > 0.55


def test_bm_accuracy_on_motorcycle(motorcycle):
    left, right, gt = motorcycle
    m = compute_matcher("bm", left, right, ndisp=64, with_right=False, with_stack=False)
    assert m.right_disparity is None and m.stack is None
    epe, cov = _epe(m.disparity, gt)
    assert 0.3 < epe < 1.6 and cov > 0.55, (epe, cov)  # measured 1.01 / 0.78


def test_stack_levels_agree_with_full_resolution(moto_sgbm, motorcycle):
    gt = motorcycle[2]
    d0 = moto_sgbm.disparity
    prev = 0.0
    for k in range(1, 4):
        s = moto_sgbm.stack[k]
        v = np.isfinite(s) & np.isfinite(d0)
        assert v.mean() > 0.5
        ratio = np.median(s[v] / d0[v])
        assert abs(ratio - 1) < 0.03, (k, ratio)
        # coarser levels are less accurate (measured EPE 1.6, 2.4, 3.5 px)
        epe, _ = _epe(s, gt)
        assert epe > prev and epe < 6
        prev = epe
    np.testing.assert_array_equal(moto_sgbm.stack[0], d0)


def test_left_right_consistency(moto_sgbm):
    """Warp the right map to the left view by brute force: most pixels agree within 1 px."""
    dl, dr = moto_sgbm.disparity, moto_sgbm.right_disparity
    H, W = dl.shape
    agree = total = 0
    for y in range(0, H, 2):  # test-side brute force over rows
        for x in range(W):
            d = dl[y, x]
            if not np.isfinite(d):
                continue
            xr = int(round(x - d))
            if 0 <= xr < W and np.isfinite(dr[y, xr]):
                total += 1
                agree += abs(d - dr[y, xr]) <= 1.0
    assert total > 0.5 * (H // 2) * W
    assert agree / total > 0.95, agree / total  # measured 0.986


def test_upsample_nan_aware():
    small = np.array([[1, 2], [np.nan, 4]], np.float32)
    near = upsample_disparity(small, (4, 4), "nearest")
    np.testing.assert_array_equal(near[2:, :2], np.nan)
    np.testing.assert_array_equal(near[:2, 2:], 2)
    bil = upsample_disparity(small, (4, 4), "bilinear")
    assert np.isnan(bil[3, 0]) and bil[0, 0] == 1 and bil[3, 3] == 4
    v = np.isfinite(bil)
    assert bil[v].min() >= 1 and bil[v].max() <= 4  # a weighted mean never leaves the valid range
    with pytest.raises(ConfigError):
        upsample_disparity(small, (4, 4), "cubic")


def test_tiny_images_do_not_crash():
    """A search range as wide as the image gives all-NaN (OpenCV's SGBM would crash)."""
    left, right = _shifted_pair(4, h=10, w=15)
    for name in ("sgbm", "bm"):
        m = compute_matcher(name, left, right, params={"num_disparities": 16})
        assert np.isnan(m.disparity).all() and np.isnan(m.stack).all() and m.stack.shape == (4, 10, 15)
    m = compute_matcher("sgbm", *_shifted_pair(8, h=40, w=120), ndisp=16)  # 1/8 level: 15x5 px
    assert np.isfinite(m.disparity).any() and np.isnan(m.stack[3]).all()


def test_image_errors():
    a = np.zeros((20, 40, 3), np.uint8)
    with pytest.raises(InputError, match="differ"):
        compute_matcher("sgbm", a, a[:, :30])
    with pytest.raises(InputError, match="uint8"):
        compute_matcher("sgbm", a.astype(np.float32), a.astype(np.float32))


# ---------------------------------------------------------------- source + cache

def _frame(tmp_path, left, right, ndisp=None, fid="scene/a"):
    from confbench.io.images import read_image  # noqa: F401  (skip cleanly below if io is missing)

    d = tmp_path / "imgs"
    d.mkdir(exist_ok=True)
    lp, rp = d / "left.png", d / "right.png"
    cv2.imwrite(str(lp), cv2.cvtColor(left, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(rp), cv2.cvtColor(right, cv2.COLOR_RGB2BGR))
    return Frame(dataset="toy", frame_id=fid, left_path=lp, right_path=rp, ndisp=ndisp)


def test_make_input_specs():
    s = make_input("sgbm")
    assert s.name == "sgbm" and s.kind == "sgbm"
    s = make_input({"type": "bm", "name": "bm-11", "block_size": 11})
    assert s.name == "bm-11" and s.params == {"block_size": 11}
    s = make_input({"type": "sgbm", "params": {"mode": "hh"}, "with_stack": False})
    assert s.params == {"mode": "hh"} and not s.with_stack
    assert make_input(s) is s
    with pytest.raises(ConfigError, match="unknown parameter"):
        make_input({"type": "sgbm", "blocksize": 3})
    with pytest.raises(UnknownNameError):
        make_input("sgmb")
    d = make_input("bm").describe()
    assert d["type"] == "bm" and d["resolved_defaults"]["block_size"] == 15


def test_cache_round_trip_and_invalidation(tmp_path, monkeypatch):
    left, right = _shifted_pair(16, h=64, w=160)
    frame = _frame(tmp_path, left, right, ndisp=32)
    cache = tmp_path / "cache"
    src = make_input({"type": "sgbm", "name": "sgbm"})
    first = src.provide(frame, cache_dir=cache)
    folder = cache / "sgbm" / "toy" / "scene"
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["a.key.json", "a.pfm", "a_right.pfm", "a_s0.pfm", "a_s1.pfm", "a_s2.pfm", "a_s3.pfm"]
    key = json.loads((folder / "a.key.json").read_text())
    assert key["key"]["ndisp"] == 32 and key["key"]["kind"] == "sgbm"

    import confbench.inputs.matchers as mt
    calls = []
    real = mt.compute_matcher
    monkeypatch.setattr(mt, "compute_matcher", lambda *a, **k: calls.append(1) or real(*a, **k))
    second = src.provide(frame, cache_dir=cache)
    assert calls == []  # read back, not recomputed
    np.testing.assert_array_equal(second.disparity, first.disparity)
    np.testing.assert_array_equal(second.right_disparity, first.right_disparity)
    np.testing.assert_array_equal(second.stack, first.stack)
    assert second.files["disparity"].endswith("a.pfm")

    # a changed parameter recomputes (and overwrites), never reuses
    src7 = make_input({"type": "sgbm", "name": "sgbm", "block_size": 7})
    third = src7.provide(frame, cache_dir=cache)
    assert calls == [1]
    fresh = real("sgbm", left, right, ndisp=32, params={"block_size": 7})
    np.testing.assert_array_equal(third.disparity, fresh.disparity)
    assert json.loads((folder / "a.key.json").read_text())["key"]["params"] == {"block_size": 7}
    src7.provide(frame, cache_dir=cache)
    assert calls == [1]
    # a changed frame ndisp invalidates too
    src7.provide(dataclasses.replace(frame, ndisp=48), cache_dir=cache)
    assert calls == [1, 1]
    # a corrupt cached map is recomputed, not trusted
    (folder / "a_s2.pfm").write_bytes(b"garbage")
    src7.provide(dataclasses.replace(frame, ndisp=48), cache_dir=cache)
    assert calls == [1, 1, 1]
    assert not [p for p in folder.iterdir() if p.name.startswith(".tmp")]


def test_inputmaps_types():
    m = InputMaps(disparity=np.ones((3, 4), np.float64))
    assert m.disparity.dtype == np.float32 and m.files == {}
    with pytest.raises(ValueError):
        InputMaps(disparity=np.ones((3, 4, 2)))


def test_sgbm_on_kitti_sample():
    """Real KITTI 2015 frame (skips without ../shared): measured EPE 0.85 px, coverage 0.82."""
    from conftest import need_shared
    from confbench.io import read_disparity, read_image

    base = need_shared("kitti2015", "training")
    left = read_image(base / "image_2" / "000046_10.png")
    right = read_image(base / "image_3" / "000046_10.png")
    gt = read_disparity(base / "disp_occ_0" / "000046_10.png", fmt="kitti")
    assert resolve_params("sgbm", left.shape[1])["num_disparities"] == 256
    m = compute_matcher("sgbm", left, right, with_right=False, with_stack=False)
    epe, cov = _epe(m.disparity, gt)
    assert 0.3 < epe < 1.3 and cov > 0.6, (epe, cov)
