"""DDCV variant *reference* (the authors' code): the public plain-array function, the
left-right step and its exact quantile.

Definition, units and conventions: :mod:`confbench.methods.ddcv` (package docstring). The
compiled paths: ``numba-auto`` uses :mod:`.kernels_numba` (symmetric against-votes with exact
integer weights, a separable float64 weight sum), ``simd-avx512`` / ``simd-avx2`` the
explicit-SIMD kernels of :mod:`.irgen_ref` on the runtime's pool (:func:`runtime.ref_conf_simd`);
both a fused warp + difference and a radix-selection quantile for the left-right step;
``backend="numpy"`` the plain :mod:`.reference`. All give bitwise-identical output.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from ...errors import ConfigError, InputError
from . import dispatch, reference, runtime
from . import kernels_numba as K
from .params import (BACKENDS, ORIENT, WEIGHTS, as_maps, check_choice, check_int, check_pos,
                     gamma_from_sums, kernel_ready, ref_weights_1d, ref_weights_int, window_offsets)
from .runtime import nblocks, threads

#: ``backend=`` values of the reference variant, those of the paper variant: "numba" = the
#: host's choice for ddcv-ref (``dispatch.selected_backend(variant="ddcv-ref")``, its own
#: measured choice; "numba-auto" for windows beyond the SIMD kernels' reach), "simd-avx512" /
#: "simd-avx2" (the explicit-SIMD pipeline: :mod:`.irgen_ref` kernels on the runtime's pool),
#: "numba-auto" (numba kernels), "numpy"
REF_BACKENDS = BACKENDS

def ddcv_ref_confidence(disp, rel, right=None, *, radius: int = 6, dilation: int = 4,
                        direction_factor: float = 0.67, jump_factor: float = 2.0,
                        stable_factor: float = 1.0, flat_px: float = 1.0, jump_px: float = 2.0,
                        weights: str = "gaussian", spatial_sigma: float = 10.0,
                        gamma: Optional[float] = None, gamma_radius: int = 1,
                        lr_check: bool = True, lr_quantile: float = 0.85,
                        prior_orientation: str = "closer", backend: str = "numba",
                        return_gamma: bool = False, stage_times: Optional[dict] = None):
    """DDCV, variant *reference* (the authors' code; see the package docstring).

    disp: (H, W) left disparity in pixels (valid where finite and > 0); rel: (H, W) relative
    depth (larger = closer unless ``prior_orientation="farther"``); right: optional right-view
    disparity (H, W), used when ``lr_check``. radius / dilation: 6 / 4 (13×13 taps over 49×49
    px). A neighbour votes against when ``|dR| > direction_factor·γ`` with opposite signs,
    ``|dR| > jump_factor·γ`` and ``|dD| < flat_px``, or ``|dR| < stable_factor·γ`` and
    ``|dD| > jump_px``. weights: "gaussian" (σs = ``spatial_sigma`` taps) | "uniform".
    gamma: fix instead of estimating; gamma_radius: window of the gamma means (1 → 3×3).
    lr_quantile: left-right threshold quantile. backend: one of :data:`REF_BACKENDS` ("numba":
    the host's measured choice for ddcv-ref; a SIMD backend the host cannot run, or with
    radius > 8, is a ConfigError). stage_times: optional dict to which the wall seconds of each
    stage are added (profiling: "prep", "gamma", "den", "conf", "lr"; on the SIMD backends
    the confidence pass is split into "den" (Σw), "votes", "merge", and "conf" keeps only the
    rest). Returns float32 (H, W) in [0, 1].
    """
    check_choice("backend", backend, REF_BACKENDS)
    check_choice("prior_orientation", prior_orientation, ORIENT)
    check_choice("weights", weights, WEIGHTS)
    radius = check_int("radius", radius, 1)
    dilation = check_int("dilation", dilation, 1)
    gamma_radius = check_int("gamma_radius", gamma_radius, 1)
    vals = {n: check_pos(n, v, allow_zero=True) for n, v in
            dict(direction_factor=direction_factor, jump_factor=jump_factor,
                 stable_factor=stable_factor, flat_px=flat_px, jump_px=jump_px).items()}
    if weights == "gaussian":
        spatial_sigma = check_pos("spatial_sigma", spatial_sigma)
    if gamma is not None:
        gamma = check_pos("gamma", gamma, allow_zero=True)
    lr_quantile = float(lr_quantile)
    if not 0.0 <= lr_quantile <= 1.0:
        raise ConfigError(f"ddcv-ref: lr_quantile must be in [0, 1], got {lr_quantile}")

    D, R = as_maps(disp, rel, "ddcv-ref")
    if right is not None and lr_check:
        right = np.asarray(right)
        if right.shape != D.shape:
            raise InputError(f"ddcv-ref: right disparity shape {right.shape} differs from "
                             f"left disparity shape {D.shape}")
    H, W = D.shape
    if H == 0 or W == 0:
        out = np.zeros((H, W), np.float32)
        return (out, float("nan")) if return_gamma else out
    laps = runtime.Laps(stage_times)
    out, gamma, Dq = _ref_conf(D, R, radius, dilation, weights, spatial_sigma, gamma, gamma_radius,
                               vals, prior_orientation == "farther", backend, laps)
    if right is not None and lr_check:  # Dq: the prepared float32 left disparity
        out[lr_unconfident(Dq, right, lr_quantile, backend=backend)] = np.float32(0)  # own array
        laps("lr")
    return (out, gamma) if return_gamma else out


def resolve_ref_backend(backend, radius):
    """The concrete backend ("simd-avx512" | "simd-avx2" | "numba-auto" | "numpy") that
    ``backend`` means here for a window of ``radius`` taps."""
    if backend == "numba":
        chosen = dispatch.selected_backend(variant="ddcv-ref").backend
        if chosen in dispatch.SIMD_ISA and not runtime.ref_simd_ok(radius):
            return "numba-auto"
        return chosen
    if backend in dispatch.SIMD_ISA:
        dispatch.check_runnable(backend)
        if not runtime.ref_simd_ok(radius):
            raise ConfigError(f"ddcv-ref: backend {backend!r} handles radius <= 8 taps (got {radius}); "
                              "use 'numba' or 'numba-auto'")
    return backend


def _with_d0(prep):
    def run(D, R, negate, radius, dilation, maxdi):
        D, R = prep(D, R, negate)
        return D, R, np.where(D == D, D, np.float32(0))  # the disparity the authors' gamma sees
    return run


def _stages(backend):
    """The stage functions of the reference variant for a concrete ``backend``: the NumPy
    reference, numba's parallel kernels ("numba-auto"), or (a SIMD backend) every stage on the
    runtime's thread pool with that ISA's explicit-SIMD kernels. ``prep`` returns (D, R, aux):
    the prepared maps and what ``gamma`` and ``conf`` take besides (D0, the disparity with 0
    for invalid; on the SIMD backends the ``runtime.RefMaps``)."""
    if backend == "numpy":
        return dict(prep=_with_d0(reference.prep_ref), gamma=reference.gamma_rows_clamped,
                    den=reference.ref_den,
                    conf=lambda D, R, aux, den, odi, odj, wq, scale, th, radius, dilation, laps:
                    reference.ref_conf(D, R, den, odi, odj, wq, scale, *th))
    if backend in dispatch.SIMD_ISA:
        isa = dispatch.SIMD_ISA[backend]

        def prep(D, R, negate, radius, dilation, maxdi):
            P = runtime.ref_prep_simd(D, R, negate, radius, dilation, maxdi)
            return P.D, P.R, P

        def gamma(P, R, odi, odj):  # a window within one pixel: the IR kernel on the pool
            if max(np.abs(odi).max(), np.abs(odj).max()) <= 1:
                return runtime.ref_gamma_simd(P, tuple(zip(odi.tolist(), odj.tolist())), isa)
            H, W = P.D.shape
            return K.gamma_rows_clamped(np.ascontiguousarray(P.Dg[1:H + 1, 1:W + 1]), R, odi, odj)

        def conf(D, R, P, den, odi, odj, wq, scale, th, radius, dilation, laps):
            return runtime.ref_conf_simd(P, den, odi, odj, wq, scale, th, radius, dilation, isa, laps=laps)

        # Σw is formed on the permuted maps inside ref_conf_simd: the den stage passes w1 on
        return dict(prep=prep, gamma=gamma, den=lambda D, R, w1, radius, dilation: w1, conf=conf)

    def conf(D, R, aux, den, odi, odj, wq, scale, th, radius, dilation, laps):
        return K.ref_conf_sym(D, R, den, odi, odj, wq, scale, *th, nblocks(D.shape[0], threads()))

    return dict(prep=_with_d0(lambda D, R, neg: K.prep_ref(kernel_ready(D), kernel_ready(R), bool(neg))),
                gamma=lambda D0, R, odi, odj: K.gamma_rows_clamped(D0, R, odi, odj), den=K.ref_den,
                conf=conf)


def _ref_conf(D, R, radius, dilation, weights, spatial_sigma, gamma, gamma_radius, vals, negate,
              backend, laps):
    """(conf, gamma, prepared D) of the reference variant (before the left-right step);
    ``laps``: a ``runtime.Laps`` stopwatch."""
    f = _stages(resolve_ref_backend(backend, radius))
    odi, odj, wq, shift = ref_weights_int(radius, dilation, weights, spatial_sigma)
    D, R, aux = f["prep"](D, R, negate, radius, dilation, int(odi.max(initial=0)))
    laps("prep")
    if gamma is None:
        gdi, gdj = window_offsets(gamma_radius, 1)
        gdi, gdj = np.concatenate([gdi, [0]]), np.concatenate([gdj, [0]])  # all 9 taps, as the code
        rR, rD, nR, nD = f["gamma"](aux, R, gdi, gdj)
        sR, sD, cR, cD = (float(np.sum(x)) for x in (rR, rD, nR, nD))
        gamma = gamma_from_sums(sR / cR if cR > 0 else 0.0, sD / cD if cD > 0 else 0.0)
    laps("gamma")
    f32 = np.float32
    w1 = ref_weights_1d(radius, weights, spatial_sigma)
    th = (f32(vals["direction_factor"] * gamma), f32(vals["jump_factor"] * gamma),
          f32(vals["stable_factor"] * gamma), f32(vals["flat_px"]), f32(vals["jump_px"]))
    den = f["den"](D, R, w1, radius, dilation)
    laps("den")  # (the SIMD backends form Σw inside "conf", in their laps "den" .. "merge")
    out = f["conf"](D, R, aux, den, odi, odj, wq, 2.0 ** -shift, th, radius, dilation, laps)
    laps("conf")
    return out, gamma, D


def lr_unconfident(disp_left, disp_right, quantile: float = 0.85, backend: str = "numba") -> np.ndarray:
    """bool (H, W): valid left pixels whose |D_L − warp(D_R)| exceeds the ``quantile`` of it.

    The quantile (linear interpolation, as ``torch.quantile``) is taken over the valid left
    pixels (the authors' maps are dense, where this is the whole map) with ``np.quantile``
    (a selection, ``np.partition``, not a sort). The compiled backends fuse the warp and the
    difference in one pass (``kernels_numba.lr_warp_diff``, the same float64 operations as
    ``reference.warp_right_to_left``, so the same mask; on the runtime's thread pool for
    the SIMD backends) and select the quantile exactly (:func:`quantile_nonneg`); ``"numpy"`` is
    the plain reference. ``backend`` as for :func:`ddcv_ref_confidence`.
    """
    check_choice("backend", backend, REF_BACKENDS)
    backend = resolve_ref_backend(backend, 1)
    if backend != "numpy":
        DL = np.asarray(disp_left)
        DL = np.ascontiguousarray(DL, np.float32)  # the reference warps the float32 map too
        DR = np.asarray(disp_right)
        DR = DR if DR.dtype in (np.float32, np.float64) else DR.astype(np.float64)
        DR = np.ascontiguousarray(DR)
        pool = backend in dispatch.SIMD_ISA  # everything on the runtime's pool there
        diff, valid = runtime.lr_warp_diff(DL, DR) if pool else K.lr_warp_diff(DL, DR, DL)
    else:
        DL = np.asarray(disp_left, np.float32)
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(DL) & (DL > 0)
        diff = None
    if not valid.any():
        return np.zeros(valid.shape, bool)
    if diff is None:
        diff = np.abs(reference.warp_right_to_left(DL, disp_right) - np.where(valid, DL, np.float32(0)))
        thr = np.quantile(diff[valid], quantile)
    else:
        thr = quantile_nonneg(diff, valid, quantile)
    return valid & (diff > thr)


def quantile_nonneg(x: np.ndarray, valid: np.ndarray, q: float):
    """``np.quantile(x[valid], q)`` (method "linear", scalar q) of a non-negative float32 map,
    bitwise as NumPy computes it, by an exact two-pass radix selection
    (``kernels_numba.nonneg_hist`` / ``nonneg_select``) instead of a partition of a copy: the
    two order statistics NumPy's partition finds, then NumPy's own interpolation arithmetic
    (``numpy.lib._function_base_impl._lerp`` on float32 scalars with a Python-float weight)."""
    x = np.ascontiguousarray(x, np.float32)
    bits = x.view(np.uint32)
    hist, n, has_nan = K.nonneg_hist(bits, np.ascontiguousarray(valid))
    if n == 0:
        raise InputError("quantile of no values")
    if has_nan:
        return np.float32(np.nan)
    virtual = (n - 1) * np.asanyarray(float(q))  # as numpy: 0-d float64
    if virtual >= n - 1:
        prev = nxt = n - 1
        prev_idx = -1
    elif virtual < 0:
        prev = nxt = prev_idx = 0
    else:
        prev_idx = int(np.floor(virtual))
        prev, nxt = prev_idx, prev_idx + 1
    gamma = float(virtual - prev_idx)
    bl, bh = K.nonneg_select(bits, np.ascontiguousarray(valid), hist, prev, nxt)
    a = np.array([bl], np.uint32).view(np.float32)[0]
    b = np.array([bh], np.uint32).view(np.float32)[0]
    with np.errstate(invalid="ignore"):  # inf - inf, as NumPy's own _lerp meets it
        d = b - a
        return (b - d * (1 - gamma)) if gamma >= 0.5 else (a + d * gamma)


dispatch.register_runner("ddcv-ref", lambda backend, D, R: ddcv_ref_confidence(D, R, backend=backend))
