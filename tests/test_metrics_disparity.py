"""Input-disparity metrics against brute-force pixel loops and hand cases."""
import numpy as np
import pytest

from confbench.errors import InputError
from confbench.metrics.disparity import (bad, d1, d1_indicator, disparity_errors, epe,
                                         fill_holes_kitti)
from conftest import need_shared


def _brute(disp, gt, valid):
    errs, d1s = [], []
    for y in range(gt.shape[0]):
        for x in range(gt.shape[1]):
            if valid[y, x]:
                e = abs(float(disp[y, x]) - float(gt[y, x]))
                errs.append(e)
                d1s.append(e > 3.0 and e > 0.05 * float(gt[y, x]))
    errs = np.array(errs)
    return {"epe": errs.mean(), "bad1": (errs > 1).mean(), "bad2": (errs > 2).mean(),
            "bad3": (errs > 3).mean(), "d1": np.mean(d1s), "n_valid": len(errs)}


def test_against_brute_force():
    rng = np.random.default_rng(0)
    gt = rng.uniform(1, 120, (23, 31)).astype(np.float32)
    disp = (gt + rng.normal(0, 4, gt.shape)).astype(np.float32)
    valid = rng.random(gt.shape) < 0.7
    got = disparity_errors(disp, gt, valid)
    ref = _brute(disp, gt, valid)
    assert got["n_valid"] == ref["n_valid"] > 0
    for k in ("epe", "bad1", "bad2", "bad3", "d1"):
        assert got[k] == pytest.approx(ref[k], rel=1e-6, abs=1e-12), k
    assert epe(disp, gt, valid) == got["epe"]
    assert bad(disp, gt, valid, 3.0) == got["bad3"]
    assert d1(disp, gt, valid) == got["d1"]
    assert bad(disp, gt, valid, 0.5) == pytest.approx(
        np.mean([abs(float(a) - float(b)) > 0.5 for a, b in zip(disp[valid], gt[valid])]))


def test_d1_hand_cases():
    #            err 3.5 at 50 (> 2.5) | 3.5 at 100 (< 5) | 2.9 at 10 | exactly 3 at 10 | 4 at 80 (= 5 %) | 4.5 at 80
    gt = np.array([[50, 100, 10, 10, 80, 80]], np.float32)
    disp = gt + np.array([[3.5, -3.5, 2.9, 3.0, 4.0, -4.5]], np.float32)
    valid = np.ones_like(gt, bool)
    flags = d1_indicator(np.abs(disp - gt)[0], gt[0])
    assert flags.tolist() == [True, False, False, False, False, True]
    assert d1(disp, gt, valid) == pytest.approx(2 / 6)
    assert bad(disp, gt, valid, 3.0) == pytest.approx(4 / 6)  # 3.5, 3.5, 4.0, 4.5 are > 3


def test_empty_and_errors():
    gt = np.ones((3, 4), np.float32)
    r = disparity_errors(gt, gt, np.zeros((3, 4), bool))
    assert r["n_valid"] == 0 and np.isnan(r["epe"]) and np.isnan(r["d1"])
    d = gt.copy()
    d[1, 1] = np.nan
    with pytest.raises(InputError, match="finite"):
        epe(d, gt, np.ones_like(gt, bool))
    assert epe(d, gt, np.isfinite(d)) == 0.0
    with pytest.raises(InputError, match="shape"):
        epe(gt[:2], gt, np.ones_like(gt, bool))


def _fill_row_brute(row):
    out = row.copy()
    ok = np.isfinite(row) & (row > 0)
    if not ok.any():
        return np.full_like(row, np.nan)
    idx = np.flatnonzero(ok)
    for x in range(row.size):
        if ok[x]:
            continue
        left = idx[idx < x]
        right = idx[idx > x]
        cands = ([row[left[-1]]] if left.size else []) + ([row[right[0]]] if right.size else [])
        out[x] = min(cands)
    return out


def test_fill_holes_hand_cases():
    n = np.nan
    d = np.array([[5, n, n, 3, n],
                  [n, 2, n, n, 7],
                  [n, n, n, n, n],
                  [4, 0, 6, -1, 6],
                  [1, 2, 3, 4, 5]], np.float32)
    f = fill_holes_kitti(d)
    assert f.dtype == np.float32
    np.testing.assert_array_equal(f[0], [5, 3, 3, 3, 3])   # inner run: min(5, 3); right border: 3
    np.testing.assert_array_equal(f[1], [2, 2, 2, 2, 7])   # left border: 2; inner: min(2, 7)
    assert np.isnan(f[2]).all()                             # no valid pixel: stays NaN
    np.testing.assert_array_equal(f[3], [4, 4, 6, 6, 6])   # 0 and negatives are holes
    np.testing.assert_array_equal(f[4], d[4])               # nothing to fill


def test_fill_holes_brute_force():
    rng = np.random.default_rng(3)
    d = rng.uniform(1, 50, (40, 37)).astype(np.float32)
    d[rng.random(d.shape) < 0.5] = np.nan
    d[5] = np.nan
    d[7, :30] = np.nan
    f = fill_holes_kitti(d)
    ref = np.stack([_fill_row_brute(r) for r in d])
    np.testing.assert_array_equal(f, ref)


def test_kitti_devkit_sample():
    """The devkit's example estimate: EPE ~2.4 px and D1 ~13.6 % after background filling."""
    import cv2  # a core dependency
    base = need_shared("kitti2015-devkit-sample")
    gt = cv2.imread(str(base / "disp_gt.png"), -1).astype(np.float32) / 256
    est = cv2.imread(str(base / "disp_est.png"), -1).astype(np.float32) / 256
    gt[gt <= 0] = np.nan
    est[est <= 0] = np.nan
    assert np.isnan(est).any()
    filled = fill_holes_kitti(est)
    valid = np.isfinite(gt)
    r = disparity_errors(filled, gt, valid)
    assert r["n_valid"] == valid.sum()
    assert r["epe"] == pytest.approx(2.4, abs=0.05)
    assert r["d1"] == pytest.approx(0.136, abs=0.001)
