"""DDCV (paper and reference variants): fast path == NumPy reference, spec brute force, properties."""
import math

import numpy as np
import pytest

from confbench.errors import ConfigError, InputError
from confbench.frame import Inputs
from confbench.methods import get_method
from confbench.methods.ddcv.paper import ddcv_confidence
from confbench.methods.ddcv.reference import warp_right_to_left
from confbench.methods.ddcv.refvariant import ddcv_ref_confidence, lr_unconfident


def quantised_maps(H, W, seed, nan_frac=0.0, step=1 / 8):
    """R and D on a coarse grid (exact float32 differences), D loosely following R."""
    rng = np.random.default_rng(seed)
    R = np.round(np.cumsum(rng.normal(size=(H, W)), axis=1) / step) * step
    D = np.round((2 * R + 30 + rng.normal(scale=1.5, size=(H, W))) / step) * step
    out = rng.random((H, W)) < 0.1  # outliers
    D[out] = rng.integers(1, 60, size=int(out.sum()))
    if nan_frac:
        D[rng.random((H, W)) < nan_frac] = np.nan
    return D.astype(np.float32), R.astype(np.float32)


def smooth_maps(H, W, seed, nan_frac=0.05):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:H, 0:W]
    R = (np.sin(x / 7.0) + np.cos(y / 5.0) + (rng.random((H, W)) < 0.05) * 2.0).astype(np.float32)
    D = (10 * R + 30 + rng.normal(scale=0.8, size=(H, W))).astype(np.float32)
    bad = rng.random((H, W)) < 0.05
    D[bad] = rng.uniform(1, 60, size=int(bad.sum()))
    D[rng.random((H, W)) < nan_frac] = np.nan
    return D, R


# --------------------------------------------------------------------------------------------
# 1. the numba path equals the NumPy reference bitwise
# --------------------------------------------------------------------------------------------
PAPER_OPTS = [dict(), dict(vc="as-printed"), dict(count_centre=True), dict(weights="gaussian", spatial_sigma=3.0),
              dict(radius=3, dilation=2), dict(gamma_radius=1), dict(prior_orientation="farther"),
              dict(gamma=0.5, sigma=3.0, jump_px=0.5),
              dict(radius=8)]
REF_OPTS = [dict(), dict(weights="uniform"), dict(radius=3, dilation=1), dict(gamma=0.3, gamma_radius=2)]


def both_equal(fn, D, R, **kw):
    a, ga = fn(D, R, backend="numba", return_gamma=True, **kw)
    b, gb = fn(D, R, backend="numpy", return_gamma=True, **kw)
    assert a.dtype == np.float32 and b.dtype == np.float32 and a.shape == D.shape
    assert ga == gb or (math.isnan(ga) and math.isnan(gb))
    np.testing.assert_array_equal(a, b)  # bitwise (NaN-free outputs)
    assert np.isfinite(a).all() and (a >= 0).all() and (a <= 1).all()
    return a


@pytest.mark.parametrize("kw", PAPER_OPTS, ids=str)
def test_paper_numba_equals_numpy(kw):
    D, R = smooth_maps(41, 57, seed=1)
    both_equal(ddcv_confidence, D, R, **kw)


@pytest.mark.parametrize("kw", REF_OPTS, ids=str)
def test_ref_numba_equals_numpy(kw):
    D, R = smooth_maps(60, 70, seed=2)
    both_equal(ddcv_ref_confidence, D, R, **kw)


@pytest.mark.parametrize("shape", [(1, 1), (3, 7), (7, 3), (2, 40), (9, 12), (11, 11), (12, 5)])
def test_tiny_images(shape):
    for seed in range(2):
        D, R = quantised_maps(*shape, seed=seed, nan_frac=0.2)
        a = both_equal(ddcv_confidence, D, R)
        both_equal(ddcv_ref_confidence, D, R)
        if shape == (1, 1):
            assert a[0, 0] == 0  # no neighbour -> 0


def test_noncontiguous_and_float64():
    D, R = smooth_maps(50, 64, seed=3)
    D64, R64 = D.astype(np.float64), R.astype(np.float64)
    cases = [(D[::2, 1::3], R[::2, 1::3]), (D.T, R.T), (D64, R64), (D64[5:30, ::2], R[5:30, ::2])]
    for d, r in cases:
        for fn in (ddcv_confidence, ddcv_ref_confidence):
            a = both_equal(fn, d, r)
            b = fn(np.ascontiguousarray(d, np.float32), np.ascontiguousarray(r, np.float32))
            np.testing.assert_array_equal(a, b)


def test_all_invalid_and_inf():
    D, R = smooth_maps(20, 20, seed=4)
    for bad in (np.full_like(D, np.nan), np.where(D > 35, np.inf, D).astype(np.float32)):
        a = both_equal(ddcv_confidence, bad, R)
        assert (a[~np.isfinite(bad)] == 0).all()
        both_equal(ddcv_ref_confidence, bad, R)
    R2 = R.copy()
    R2[3:6, 3:6] = np.nan
    assert (both_equal(ddcv_confidence, D, R2)[3:6, 3:6] == 0).all()
    assert (both_equal(ddcv_ref_confidence, D, R2)[3:6, 3:6] == 0).all()


# --------------------------------------------------------------------------------------------
# 2. brute force from the spec text (per-pixel Python loops, float64)
# --------------------------------------------------------------------------------------------
def brute_paper(D, R, radius=5, dilation=1, sigma=2.0, printed=False, count_centre=False):
    H, W = D.shape
    D = D.astype(np.float64)
    R = R.astype(np.float64)
    valid = np.isfinite(D) & np.isfinite(R)
    win = [(a * dilation, b * dilation) for a in range(-radius, radius + 1)
           for b in range(-radius, radius + 1) if (a, b) != (0, 0)]

    def nbrs(i, j):
        for di, dj in win:
            k, l = i + di, j + dj
            if 0 <= k < H and 0 <= l < W and valid[k, l]:
                yield k, l

    sr = sd = 0.0
    for i in range(H):
        for j in range(W):
            if valid[i, j]:
                for k, l in nbrs(i, j):
                    sr += abs(R[i, j] - R[k, l])
                    sd += abs(D[i, j] - D[k, l])
    gamma = sr / sd
    C = np.zeros((H, W))
    for i in range(H):
        for j in range(W):
            if not valid[i, j]:
                continue
            votes = []
            for k, l in nbrs(i, j):
                dR, dD = R[i, j] - R[k, l], D[i, j] - D[k, l]
                frc = 1 if dR * dD >= 0 else 0
                stable, disc = abs(dR) <= gamma, abs(dR) >= gamma * sigma
                if not printed:  # prose: stable -> mild, discontinuous -> must vary
                    fvc = (0 if stable and abs(dD) > sigma else 1) * (0 if disc and abs(dD) < 1 else 1)
                else:  # literal typeset equation, Θ(x) = [x >= 0]
                    th = lambda x: 1 if x >= 0 else 0
                    fvc = th(th(abs(dR) - gamma * sigma) * (1 - abs(dD))) * \
                        th(th(gamma - abs(dR)) * (abs(dD) - sigma))
                votes.append(frc * fvc)
            if votes:
                C[i, j] = (sum(votes) + 1) / (len(votes) + 1) if count_centre else sum(votes) / len(votes)
    return C, gamma


def brute_ref(D, R, radius=6, dilation=4, sig_s=10.0):
    H, W = D.shape
    D = np.where(np.isfinite(D) & (D > 0), D, 0).astype(np.float64)
    R = R.astype(np.float64)
    cl = lambda v, n: min(max(v, 0), n - 1)
    gr = gd = 0.0
    for i in range(H):
        for j in range(W):
            for a in (-1, 0, 1):
                for b in (-1, 0, 1):
                    gr += abs(R[cl(i + a, H), cl(j + b, W)] - R[i, j])
                    gd += abs(D[cl(i + a, H), cl(j + b, W)] - D[i, j])
    thr = gr / gd
    C = np.zeros((H, W))
    for i in range(H):
        for j in range(W):
            if D[i, j] <= 0:
                continue
            ws, against = [], []
            for a in range(-radius, radius + 1):
                for b in range(-radius, radius + 1):
                    k, l = i + a * dilation, j + b * dilation
                    if not (0 <= k < H and 0 <= l < W) or D[k, l] <= 0:
                        continue
                    dR, dD = R[k, l] - R[i, j], D[k, l] - D[i, j]
                    bad = ((abs(dR) > 0.67 * thr and np.sign(dR) * dD < 0)
                           or (abs(dR) > 2 * thr and abs(dD) < 1) or (abs(dR) < thr and abs(dD) > 2))
                    ws.append(math.exp(-(a * a + b * b) / sig_s ** 2))
                    against.append(bad)
            w = np.array(ws) / sum(ws)
            C[i, j] = 1 - float(np.sum(w * np.array(against)))
    return C, thr


@pytest.mark.parametrize("printed", [False, True])
@pytest.mark.parametrize("seed", [0, 1])
def test_paper_matches_brute_force(printed, seed):
    D, R = quantised_maps(9, 12, seed=seed, nan_frac=0.1)
    Cb, gb = brute_paper(D, R, printed=printed)
    for backend in ("numpy", "numba"):
        C, g = ddcv_confidence(D, R, vc="as-printed" if printed else "prose", backend=backend,
                               return_gamma=True)
        assert g == pytest.approx(gb, rel=1e-6)
        np.testing.assert_allclose(C, Cb, rtol=0, atol=1e-7)
    assert 0.05 < Cb[np.isfinite(D)].mean() < 0.999  # a non-trivial case


def test_paper_brute_force_options():
    D, R = quantised_maps(10, 13, seed=5, nan_frac=0.1)
    Cb, _ = brute_paper(D, R, radius=2, dilation=2, sigma=3.0, count_centre=True)
    C = ddcv_confidence(D, R, radius=2, dilation=2, sigma=3.0, count_centre=True)
    np.testing.assert_allclose(C, Cb, rtol=0, atol=1e-7)


@pytest.mark.parametrize("seed", [0, 1])
def test_ref_matches_brute_force(seed):
    D, R = quantised_maps(21, 26, seed=seed, nan_frac=0.1)
    Cb, gb = brute_ref(D, R)
    for backend in ("numpy", "numba"):
        C, g = ddcv_ref_confidence(D, R, backend=backend, return_gamma=True)
        assert g == pytest.approx(gb, rel=1e-9)
        np.testing.assert_allclose(C, Cb, rtol=0, atol=2e-7)
    assert 0.05 < Cb[np.isfinite(D)].mean() < 0.999


# --------------------------------------------------------------------------------------------
# 3. properties
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fn", [ddcv_confidence, ddcv_ref_confidence])
def test_affine_invariance_in_prior(fn):
    D, R = quantised_maps(40, 50, seed=7, nan_frac=0.05, step=1 / 16)
    base = fn(D, R)
    np.testing.assert_array_equal(fn(D, 4 * R + 2), base)  # exact arithmetic: identical
    other = fn(D, (2.7 * R - 1.3).astype(np.float32))  # rounding may move a rare threshold tie
    assert np.mean(other != base) < 0.01
    assert np.abs(other - base).max() < 0.1
    flipped = fn(D, -R, prior_orientation="farther")
    np.testing.assert_array_equal(flipped, base)


@pytest.mark.parametrize("fn", [ddcv_confidence, ddcv_ref_confidence])
def test_linear_disparity_gets_full_confidence_and_flip_lowers_it(fn):
    H, W = 60, 80
    y, x = np.mgrid[0:H, 0:W]
    R = np.round((np.sin(x / 9.0) * 3 + y / 7.0 + (x > 40) * 4) * 16) / 16
    D = (2 * R + 10).astype(np.float32)  # D = k R + c > 0, k > 0, exact in float32
    R = R.astype(np.float32)
    C = fn(D, R)
    assert (C[10:-10, 10:-10] == 1).all()
    assert C.min() == 1  # with exact arithmetic even the border pixels
    Df = D.copy()
    patch = (slice(20, 40), slice(20, 40))
    Df[patch] = 2 * D[patch].mean() - D[patch]  # disparity variation now opposes the prior
    Cf = fn(Df, R)
    assert Cf[patch].mean() < C[patch].mean() - 0.2
    assert Cf[25:35, 25:35].mean() < 0.9


def test_as_printed_vs_prose_direction():
    # prior flat everywhere except a step; disparity follows the step and is flat elsewhere
    H, W = 30, 30
    R = np.zeros((H, W), np.float32)
    R[:, 15:] = 1.0
    D = np.where(R > 0, 20.0, 10.0).astype(np.float32)
    D += np.float32(0.01) * np.arange(W, dtype=np.float32)  # some small variation so gamma is finite
    prose = ddcv_confidence(D, R)
    printed = ddcv_confidence(D, R, vc="as-printed")
    # consistent scene: prose accepts (almost) everything, as-printed rejects the flat pairs
    assert prose.mean() > 0.99
    assert printed.mean() < prose.mean() - 0.5
    # the as-printed reading prefers a disparity jump where the prior is flat
    Dj = D.copy()
    Dj[:, 5:10] += 15.0  # jump of 15 px with no change of R
    p2, q2 = ddcv_confidence(Dj, R), ddcv_confidence(Dj, R, vc="as-printed")
    assert p2[:, 5:10].mean() < prose[:, 5:10].mean()
    assert q2[:, 5:10].mean() > printed[:, 5:10].mean()


def test_count_centre_relation():
    D, R = smooth_maps(30, 30, seed=9, nan_frac=0.0)
    c0 = ddcv_confidence(D, R)
    c1 = ddcv_confidence(D, R, count_centre=True)
    inner = (slice(5, -5), slice(5, -5))
    np.testing.assert_allclose(c1[inner], (c0[inner] * 120 + 1) / 121, rtol=0, atol=1e-6)


# --------------------------------------------------------------------------------------------
# 4. left-right step, registry, errors
# --------------------------------------------------------------------------------------------
def test_lr_step():
    H, W = 20, 60
    rng = np.random.default_rng(10)
    DL = np.full((H, W), 5.0, np.float32)
    DR = DL.copy()
    flagged = lr_unconfident(DL, DR, 0.85)
    assert not flagged[:, 8:].any()  # consistent pair: only the left band without a match
    DR2 = DR.copy()
    DR2[5:10, 30:40] = 40.0
    warped = warp_right_to_left(DL, DR2)
    assert warped[7, 36] == pytest.approx(40.0, abs=1e-4)
    flagged2 = lr_unconfident(DL, DR2, 0.85)
    assert flagged2[5:10, 36:44].all()
    R = rng.normal(size=(H, W)).astype(np.float32)
    c_lr = ddcv_ref_confidence(DL, R, DR2)
    c_no = ddcv_ref_confidence(DL, R, DR2, lr_check=False)
    assert (c_lr[flagged2] == 0).all()
    np.testing.assert_array_equal(c_lr[~flagged2], c_no[~flagged2])


def test_registered_methods():
    D, R = smooth_maps(30, 40, seed=11)
    m = get_method("ddcv")
    assert m.family == "prior-guided" and m.needs == frozenset({"disparity", "reldepth"})
    assert m.higher_is_better
    np.testing.assert_array_equal(m(Inputs(disparity=D, reldepth=R)), ddcv_confidence(D, R))
    mr = get_method("ddcv-ref", lr_check=True)
    DR = np.roll(D, -3, axis=1)
    out = mr(Inputs(disparity=D, reldepth=R, right_disparity=DR))
    np.testing.assert_array_equal(out, ddcv_ref_confidence(D, R, DR))
    assert get_method("ddcv", radius=3)(Inputs(disparity=D, reldepth=R)).shape == D.shape


def test_errors():
    D, R = smooth_maps(10, 12, seed=12)
    with pytest.raises(InputError, match=r"\(10, 11\).*\(10, 12\)"):
        ddcv_confidence(D, R[:, :11])
    with pytest.raises(InputError, match="2-D"):
        ddcv_ref_confidence(D[None], R[None])
    with pytest.raises(InputError, match="right disparity"):
        ddcv_ref_confidence(D, R, D[:5])
    for kw in (dict(vc="typo"), dict(radius=0), dict(radius=128), dict(backend="cuda"), dict(sigma=-1),
               dict(prior_orientation="near"), dict(weights="box")):
        with pytest.raises(ConfigError):
            ddcv_confidence(D, R, **kw)
    with pytest.raises(ConfigError):
        ddcv_ref_confidence(D, R, lr_quantile=1.5)
