"""DDCV fast paths: explicit-SIMD kernels, the auto-vectorised numba kernels and the fused
left-right step, each bitwise equal to the NumPy reference (no timing here: benchmarks/)."""
import numpy as np
import pytest

from confbench.methods import ddcv_kernel as K
from confbench.methods.ddcv import (ddcv_confidence, ddcv_ref_confidence, lr_unconfident,
                                    quantile_nonneg)

from test_ddcv import quantised_maps, smooth_maps


def _equal3(D, R, **kw):
    """numba (SIMD where applicable), numba-auto and numpy give the same bits and gamma."""
    outs = [ddcv_confidence(D, R, backend=b, return_gamma=True, **kw)
            for b in ("numba", "numba-auto", "numpy")]
    for c, g in outs[:2]:
        np.testing.assert_array_equal(c, outs[2][0])
        assert g == outs[2][1]
    return outs[0][0]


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
    from confbench.methods.ddcv import _simd_ok

    assert _simd_ok(8, 16) and not _simd_ok(9, 9) and not _simd_ok(5, 17)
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


def test_simd_kernel_isa_reported():
    """The compiled kernels' assembly is available (benchmarks report the vector ISA)."""
    from confbench.methods.ddcv import window_offsets

    odi, odj = window_offsets(5, 1, forward=True)
    _, asm = K.simd_kernel("votes", tuple(zip(odi.tolist(), odj.tolist())))
    assert "vsubps" in asm or "subps" in asm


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


@pytest.mark.parametrize("printed", [False, True])
def test_portable_votes_kernel_equals_masked_one(printed):
    """The portable IR (CPUs without AVX-512) counts the same votes as the masked-instruction
    IR used on AVX-512 hosts (on such a host both run here)."""
    from confbench.methods.ddcv import window_offsets

    D, R = smooth_maps(29, 70, seed=12)
    H, W = D.shape
    Dp, Rp = K.simd_prep(D, R, False, 5, 1, 2)
    odi, odj = window_offsets(5, 1, forward=True)
    offs = tuple(zip(odi.tolist(), odj.tolist()))
    f32 = np.float32
    th = (f32(0.3), f32(0.6), f32(2.0), f32(1.0))
    a, _ = K.simd_votes(Dp, Rp, H, offs, th, printed, 1, 3, "votes")
    b, _ = K.simd_votes(Dp, Rp, H, offs, th, printed, 1, 3, "votes-portable")
    np.testing.assert_array_equal(a, b)
    assert a.sum() > 0
