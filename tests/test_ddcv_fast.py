"""DDCV fast paths: the explicit-SIMD kernels (AVX-512 and AVX2 designs), the portable
numba kernels and the fused left-right step, each bitwise equal to the NumPy reference
(no timing here: benchmarks/)."""
import numpy as np
import pytest

from confbench.methods.ddcv import jit, runtime
from confbench.methods.ddcv.irgen import AVX2, AVX512
from confbench.methods.ddcv.paper import ddcv_confidence
from confbench.methods.ddcv.params import paper_spec
from confbench.methods.ddcv.refvariant import ddcv_ref_confidence, lr_unconfident, quantile_nonneg

from test_ddcv import quantised_maps, smooth_maps

#: the explicit-SIMD designs this host can run (an AVX-512 host runs both)
SIMD = [f"simd-{i.name}" for i in (AVX512, AVX2) if not jit.isa_missing(i)]


def _equal3(D, R, **kw):
    """Every backend (the dispatched "numba", each runnable explicit-SIMD design where the
    options allow it, numba-auto) gives the NumPy reference's bits and gamma."""
    simd = SIMD if runtime.simd_ok(paper_spec(**kw)) else []
    ref = ddcv_confidence(D, R, backend="numpy", return_gamma=True, **kw)
    for b in ["numba", *simd, "numba-auto"]:
        c, g = ddcv_confidence(D, R, backend=b, return_gamma=True, **kw)
        np.testing.assert_array_equal(c, ref[0], err_msg=b)
        assert g == ref[1], b
    return ref[0]


@pytest.mark.parametrize("shape", [(1, 1), (1, 17), (5, 16), (6, 33), (23, 47), (40, 129)])
def test_simd_shapes_and_tile_tails(shape):
    for seed in range(2):
        D, R = quantised_maps(*shape, seed=seed, nan_frac=0.15)
        _equal3(D, R)


@pytest.mark.parametrize("kw", [dict(), dict(vc="as-printed"), dict(count_centre=True),
                                dict(radius=4, dilation=2), dict(radius=8), dict(gamma_radius=16),
                                dict(radius=2, gamma_radius=3), dict(gamma=0.7),
                                dict(prior_orientation="farther", sigma=1.5, jump_px=0.5)],
                         ids=str)
def test_simd_options(kw):
    D, R = smooth_maps(37, 83, seed=5)
    _equal3(D, R, **kw)


def test_wide_windows_use_auto_kernels():
    """Windows beyond the SIMD kernels' reach (radius·dilation > 8) take the numba-auto path."""
    ok = lambda **kw: runtime.simd_ok(paper_spec(**kw))
    assert ok(radius=8, gamma_radius=16) and not ok(radius=3, dilation=3) and not ok(gamma_radius=17)
    assert not ok(weights="gaussian")
    D, R = smooth_maps(30, 50, seed=6)
    _equal3(D, R, radius=3, dilation=3)


def test_simd_special_values():
    """±inf, NaN in either map, denormal and zero differences, sign-of-product corner cases."""
    rng = np.random.default_rng(3)
    H, W = 19, 41
    D = rng.integers(0, 4, (H, W)).astype(np.float32) * np.float32(0.5)
    R = rng.integers(-2, 3, (H, W)).astype(np.float32) * np.float32(1e-38)  # tiny: products underflow
    R[rng.random((H, W)) < 0.1] = np.float32(1e-45)
    D[rng.random((H, W)) < 0.05] = np.inf
    R[rng.random((H, W)) < 0.05] = -np.inf
    D[rng.random((H, W)) < 0.05] = np.nan
    R[rng.random((H, W)) < 0.05] = np.nan
    _equal3(D, R)
    _equal3(D, R, gamma=1e-38)


def test_quantile_nonneg_equals_numpy():
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 7, 100, 5000):
        for trial in range(6):
            x = np.abs(rng.normal(size=n)).astype(np.float32) * np.float32(10.0 ** rng.uniform(-3, 3))
            if trial % 2:
                x = np.round(x * 4) / np.float32(4)  # ties
            if trial == 3:
                x[: n // 2] = 0
            if trial == 4 and n > 3:
                x[1] = np.inf
            v = rng.random(n) < 0.8
            v[0] = True
            for q in (0.0, 1 / 3, 0.5, 0.85, 0.999, 1.0):
                r = quantile_nonneg(x[None], v[None], q)
                e = np.quantile(x[v], q)
                assert (r == e or (np.isnan(r) and np.isnan(e))) and type(r) is type(e), (n, trial, q)


@pytest.mark.parametrize("right_dtype", [np.float32, np.float64])
def test_lr_fused_equals_numpy(right_dtype):
    D, R = smooth_maps(31, 77, seed=8)
    rng = np.random.default_rng(8)
    DR = (D + rng.normal(scale=0.7, size=D.shape)).astype(right_dtype)
    DR[rng.random(D.shape) < 0.05] = np.nan
    DR[0, :3] = np.inf
    DR[1, :3] = -5
    DL = D.copy()
    DL[2, :4] = -1
    DL[3, :2] = np.inf
    for q in (0.5, 0.85, 1.0):
        a = lr_unconfident(DL, DR, q, backend="numba")
        b = lr_unconfident(DL, DR, q, backend="numpy")
        np.testing.assert_array_equal(a, b)
        assert a.any() or q == 1.0
    np.testing.assert_array_equal(ddcv_ref_confidence(DL, R, DR, backend="numba"),
                                  ddcv_ref_confidence(DL, R, DR, backend="numpy"))
    no_valid = np.full(D.shape, np.nan, np.float32)
    assert not lr_unconfident(no_valid, DR, backend="numba").any()
