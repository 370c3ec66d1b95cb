"""AD-Census matcher (inputs adcensus / adcensus-sgm) against brute-force references."""
import numpy as np
import pytest

from conftest import need_shared
from test_cost_reference import box_volume, raw_volume, sgm_volume, wta

from confbench.errors import ConfigError
from confbench.frame import Frame
from confbench.inputs.adcensus import compute_adcensus, resolve_params, self_matching_volumes
from confbench.inputs.base import make_input


def _pair(h=7, w=18, shift=3, seed=0):
    rng = np.random.default_rng(seed)
    R = rng.integers(0, 256, (h, w + shift, 3)).astype(np.uint8)
    L = R[:, :w].copy()
    R = np.ascontiguousarray(R[:, shift:shift + w])  # left x ~ right x - shift
    noise = rng.integers(-6, 7, L.shape)
    L = np.clip(L.astype(int) + noise, 0, 255).astype(np.uint8)
    return L, R


def test_cost_volumes_match_bruteforce():
    L, R = _pair()
    D = 6
    for radius in (0, 1, 2):
        m = compute_adcensus(L, R, "adcensus", params=dict(num_disparities=D, box_radius=radius))
        ref = box_volume(raw_volume(L, R, D), radius) if radius else raw_volume(L, R, D)
        np.testing.assert_allclose(m.cost_volume, ref, rtol=1e-5, atol=1e-6)
        refr = raw_volume(L, R, D, right_view=True)
        refr = box_volume(refr, radius) if radius else refr
        np.testing.assert_allclose(m.right_cost_volume, refr, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(m.disparity, wta(ref).astype(np.float32), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(m.right_disparity, wta(refr).astype(np.float32), rtol=1e-5, atol=1e-5)
    assert np.isinf(m.cost_volume[3, :, :3]).all() and np.isfinite(m.cost_volume[3, :, 3:]).all()


@pytest.mark.parametrize("paths", [4, 8])
def test_sgm_matches_bruteforce(paths):
    L, R = _pair(h=6, w=14, seed=paths)
    D, p1, p2 = 5, 0.3, 1.1
    m = compute_adcensus(L, R, "adcensus-sgm",
                         params=dict(num_disparities=D, box_radius=1, paths=paths, p1=p1, p2=p2, threads=2))
    agg = box_volume(raw_volume(L, R, D), 1)
    ref = sgm_volume(agg, p1, p2, paths)
    np.testing.assert_allclose(m.cost_volume, ref, rtol=2e-5, atol=2e-5)
    refr = sgm_volume(box_volume(raw_volume(L, R, D, right_view=True), 1), p1, p2, paths)
    np.testing.assert_allclose(m.right_cost_volume, refr, rtol=2e-5, atol=2e-5)
    np.testing.assert_allclose(m.disparity, wta(ref).astype(np.float32), rtol=1e-4, atol=1e-4)
    # threads do not change the result
    m1 = compute_adcensus(L, R, "adcensus-sgm",
                          params=dict(num_disparities=D, box_radius=1, paths=paths, p1=p1, p2=p2, threads=1))
    np.testing.assert_array_equal(m1.cost_volume, m.cost_volume)


def test_wta_integer_when_no_subpixel_and_volume_flags():
    L, R = _pair(seed=3)
    m = compute_adcensus(L, R, "adcensus", params=dict(num_disparities=6, subpixel=False),
                         with_right=False, left_volume=False, right_volume=False)
    assert m.cost_volume is None and m.right_cost_volume is None and m.right_disparity is None
    ok = np.isfinite(m.disparity)
    assert ok.any() and np.array_equal(m.disparity[ok], np.round(m.disparity[ok]))
    assert (m.disparity[ok] > 0).all()


def test_self_matching_volumes_bruteforce():
    L, _ = _pair(seed=5)
    pos, neg = self_matching_volumes(L, 3, dict(box_radius=1))
    np.testing.assert_allclose(pos, box_volume(raw_volume(L, L, 4), 1), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(neg, box_volume(raw_volume(L, L, 4, right_view=True), 1), rtol=1e-5, atol=1e-6)
    assert np.allclose(pos[0], 0) and np.allclose(neg[0], 0)


def test_params_validated():
    with pytest.raises(ConfigError, match="unknown parameter"):
        make_input({"type": "adcensus", "bogus": 1})
    with pytest.raises(ConfigError, match="paths must be 4 or 8"):
        make_input({"type": "adcensus-sgm", "paths": 6})
    with pytest.raises(ConfigError, match="census_width"):
        make_input({"type": "adcensus", "census_width": 8})
    assert resolve_params("adcensus", 100, 64.2)["num_disparities"] == 65
    assert resolve_params("adcensus", 100, None)["num_disparities"] == 99  # 192 capped at width - 1
    assert resolve_params("adcensus", 1242, None)["num_disparities"] == 192


def _frame(tmp_path, L, R):
    import cv2
    lp, rp = tmp_path / "l.png", tmp_path / "r.png"
    cv2.imwrite(str(lp), cv2.cvtColor(L, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(rp), cv2.cvtColor(R, cv2.COLOR_RGB2BGR))
    return Frame(dataset="synthetic", frame_id="f0", left_path=lp, right_path=rp, ndisp=6)


def test_provide_needs_and_cache(tmp_path):
    L, R = _pair(h=9, w=20, seed=7)
    fr = _frame(tmp_path, L, R)
    src = make_input({"type": "adcensus-sgm", "paths": 4})
    cache = tmp_path / "cache"
    m0 = src.provide(fr, cache, needs={"disparity"})
    assert m0.cost_volume is None and m0.right_cost_volume is None
    assert (cache / "adcensus-sgm" / "synthetic" / "f0.key.json").exists()
    m1 = src.provide(fr, cache, needs={"disparity"})  # from the cache
    assert "cache_key" in m1.files
    np.testing.assert_array_equal(m1.disparity, m0.disparity)
    m2 = src.provide(fr, cache, needs={"disparity", "cost_volume"})
    assert m2.cost_volume is not None and m2.right_cost_volume is None
    # the disparity travelling with the volume is that volume's own WTA
    np.testing.assert_array_equal(m2.disparity, wta(m2.cost_volume.astype(np.float64)).astype(np.float32))
    m3 = src.provide(fr, None)  # needs unknown: everything
    assert m3.cost_volume is not None and m3.right_cost_volume is not None
    d = src.describe()
    assert d["type"] == "adcensus-sgm" and "cost_volume" in d["provides"]


@pytest.mark.shared
def test_kitti_quality():
    root = need_shared("kitti2015", "training")
    from confbench.io.disparity import read_disparity
    from confbench.io.images import read_image

    L = read_image(root / "image_2" / "000046_10.png")[:200]
    R = read_image(root / "image_3" / "000046_10.png")[:200]
    gt = read_disparity(root / "disp_occ_0" / "000046_10.png", fmt="kitti")[:200]
    res = {}
    for kind in ("adcensus", "adcensus-sgm"):
        m = compute_adcensus(L, R, kind, params=dict(threads=2), with_right=False, right_volume=False)
        ok = np.isfinite(gt) & np.isfinite(m.disparity)
        e = np.abs(m.disparity - gt)[ok]
        res[kind] = np.mean((e > 3) & (e > 0.05 * gt[ok]))
        assert ok.sum() > 0.9 * np.isfinite(gt).sum()
    # measured on this crop: local ~0.2, SGM ~0.07; SGM must clearly beat the local matcher
    assert res["adcensus-sgm"] < 0.15 and res["adcensus"] < 0.35 and res["adcensus-sgm"] < res["adcensus"]
