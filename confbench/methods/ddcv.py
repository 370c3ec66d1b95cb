"""DDCV, Disparity-Depth Consistency Voting (spec: docs ddcv.md), in two named variants.

``ddcv`` (variant *paper*)
    The method as the paper describes it. For a pixel p and a window neighbour q,
    ``dR = R(p) - R(q)`` and ``dD = D(p) - D(q)``. Vote ``v = F_RC * F_VC`` with
    ``F_RC = [dR * dD >= 0]`` (the float32 product, as typeset; a product that underflows to
    ±0, i.e. |dR·dD| < 1.4e-45, counts as agreement) and, with
    ``gamma`` the global scale and ``sigma`` (= 2):

    * ``vc="prose"`` (default, the paper's text and the authors' code):
      ``F_VC = Θ(Θ(γ·s − |dR|)·(σ_m − |dD|)) · Θ(Θ(|dR| − γ·σ_j)·(|dD| − j))``, i.e. where
      the relative depth is *stable* (``|dR| <= gamma*stable_scale``) the disparity must be
      mild (``|dD| <= mild_px``, default sigma); where it is *discontinuous*
      (``|dR| >= gamma*jump_scale``, default gamma*sigma) the disparity must vary
      (``|dD| >= jump_px``, default 1 px); otherwise no constraint.
    * ``vc="as-printed"``: the typeset equation taken literally,
      ``F_VC = Θ(Θ(|dR| − γσ)·(1 − |dD|)) · Θ(Θ(γ − |dR|)·(|dD| − σ))``: where the relative
      depth is discontinuous the disparity must be FLAT (``|dD| <= jump_px``) and where it is
      stable the disparity must JUMP (``|dD| >= mild_px``). On a smooth scene whose disparity
      follows the prior this rejects almost every pair, so its confidence is lower than the
      prose reading's wherever the scene is locally smooth.

    ``Θ(x) = 1 if x >= 0``. Neighbours: the ``(2·radius+1)²−1`` window offsets times
    ``dilation`` (11×11, dilation 1 by default) inside the image with finite D and R;
    ``m`` is their number. ``C(p) = sum(v) / m`` (uniform weights) or
    ``sum(w·v) / sum(w)`` (``weights="gaussian"``). With ``count_centre=True`` the centre is an
    extra always-positive vote (``(sum v + 1) / (m + 1)``), which changes no ranking among
    pixels with equal m. Invalid centre (non-finite D or R) → 0; no valid neighbour → 0.
    ``gamma = Σ|dR| / Σ|dD|`` over all valid window pairs of the image (each unordered pair
    once, which leaves the ratio unchanged; per-pixel partial sums in float32, row and image
    totals in float64). ``gamma_radius`` selects a different dilation-1 window for it;
    ``gamma=`` fixes it. Thresholds are compared in float32.

``ddcv-ref`` (variant *reference*)
    What the authors' code computes (CwLiuzzZ/Un-ViTAStereo, ``LoRa_Window_Vote_test`` called
    by ``component_generate``): 13×13 taps with dilation 4, ``dR = R(q) - R(p)``,
    ``dD = D(q) - D(p)``; a neighbour votes AGAINST p when ``|dR| > 0.67γ`` and ``dD`` has the
    opposite sign of ``dR``, or ``|dR| > 2γ`` and ``|dD| < 1``, or ``|dR| < γ`` and
    ``|dD| > 2``. Weights ``exp(−a²/σs²)·exp(−b²/σs²) = exp(−(a² + b²)/σs²)`` in tap units
    (σs = 10), normalised over the valid taps *including the centre*;
    ``C = 1 − Σ w·against / Σ w``. ``gamma`` = mean over the map of the |3×3-neighbour
    differences| of R (replicate border, invalid D counted as 0, as the authors' code sees it)
    over the same mean for D. A tap is valid when it is inside the image with finite D > 0
    (and finite R: a NaN prior, which the authors' code never gets, makes the tap invalid and
    is left out of the R mean). Invalid centre → 0 (the authors' code computes a meaningless
    score there); no valid tap → 0. Against-votes are symmetric in (p, q), so each unordered
    pair is evaluated once; the against-weights are summed as exact integers (each weight
    rounded to a multiple of 2**-22 for 13×13 taps; see ``ref_weights_int``) and ``Σ w`` over
    valid taps is a separable float64 sum of the unrounded weights.
    Left-right step (``lr_check=True`` and a right disparity given): the right disparity is
    warped to the left view the authors' way (bilinear, zero outside, sample position
    ``x − D_L·(W−1)/W``), and the pixels whose ``|D_L − warp(D_R)|`` exceeds the
    ``lr_quantile`` (0.85) quantile of that difference over the valid left pixels get
    confidence 0 (score 1).

Units: D in pixels (larger = closer, NaN = invalid), R relative inverse depth (larger =
closer unless ``prior_orientation="farther"``, which negates it). Output float32 (H, W) in
[0, 1], higher = more confident.

``backend="numba"`` (default) runs :mod:`confbench.methods.ddcv_kernel`; ``backend="numpy"``
the plain NumPy reference below. Both give bitwise-identical output: vote counts and the
reference variant's against-weights are exact integers, and every float sum (gamma sums,
Gaussian-weight sums) is accumulated in the same per-pixel order by both backends.
"""
from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np

from ..errors import ConfigError, InputError
from .base import register_method

_BACKENDS = ("numba", "numba-auto", "numpy")
_VC = ("prose", "as-printed")
_ORIENT = ("closer", "farther")
_WEIGHTS = ("uniform", "gaussian")


# --------------------------------------------------------------------------------------------
# parameter handling shared by both backends
# --------------------------------------------------------------------------------------------
def window_offsets(radius: int, dilation: int, forward: bool = False) -> Tuple[np.ndarray, np.ndarray]:
    """Row-major window offsets (a·dilation, b·dilation), |a|, |b| <= radius, centre excluded.

    ``forward=True`` keeps one offset of each ± pair (a > 0, or a == 0 and b > 0).
    Returns (di, dj) int64 arrays.
    """
    a, b = np.meshgrid(np.arange(-radius, radius + 1), np.arange(-radius, radius + 1), indexing="ij")
    a, b = a.ravel(), b.ravel()
    keep = (a > 0) | ((a == 0) & (b > 0)) if forward else ~((a == 0) & (b == 0))
    return (a[keep] * dilation).astype(np.int64), (b[keep] * dilation).astype(np.int64)


def tap_weights(radius: int, weights: str, spatial_sigma: float) -> np.ndarray:
    """Weights of the non-centre taps (row-major), ``exp(-(a²+b²)/σs²)`` or 1; float64."""
    a, b = np.meshgrid(np.arange(-radius, radius + 1), np.arange(-radius, radius + 1), indexing="ij")
    a, b = a.ravel(), b.ravel()
    keep = ~((a == 0) & (b == 0))
    if weights == "uniform":
        return np.ones(int(keep.sum()), np.float64)
    return np.exp(-(a[keep] ** 2 + b[keep] ** 2) / float(spatial_sigma) ** 2).astype(np.float64)


def _check_choice(name, value, choices):
    if value not in choices:
        raise ConfigError(f"ddcv: {name}={value!r} is not one of {choices}")


def _check_int(name, value, lo):
    if isinstance(value, bool) or int(value) != value or value < lo:
        raise ConfigError(f"ddcv: {name} must be an integer >= {lo}, got {value!r}")
    return int(value)


def _check_pos(name, value, allow_zero=False):
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ConfigError(f"ddcv: {name} must be a finite number {'>=' if allow_zero else '>'} 0, got {value!r}")
    return v


def _as_maps(disp, rel, what: str):
    """Validate shapes; returns the two arrays (not copied)."""
    if disp is None or rel is None:
        raise InputError(f"{what}: both a disparity map and a relative-depth map are required")
    d = np.asarray(disp)
    r = np.asarray(rel)
    if d.ndim != 2:
        raise InputError(f"{what}: disparity must be a 2-D (H, W) map, got shape {d.shape}")
    if r.shape != d.shape:
        raise InputError(f"{what}: relative depth shape {r.shape} differs from disparity shape "
                         f"{d.shape}; resize the prior to the disparity resolution first")
    for name, x in (("disparity", d), ("relative depth", r)):
        if not (np.issubdtype(x.dtype, np.floating) or np.issubdtype(x.dtype, np.integer)):
            raise InputError(f"{what}: {name} must be a real-valued array, got dtype {x.dtype}")
    return d, r


def _nblocks(H: int) -> int:
    import numba

    return max(1, min(H, 4 * numba.get_num_threads()))


def gamma_from_sums(sR: float, sD: float) -> float:
    """gamma = sR / sD; sD == 0 → inf (or 1 when sR == 0 too / nothing to compare)."""
    if not (sD > 0):
        return math.inf if sR > 0 else 1.0
    return sR / sD


# --------------------------------------------------------------------------------------------
# NumPy reference (plain, vectorised per offset)
# --------------------------------------------------------------------------------------------
def _np_prep_paper(D, R, negate):
    D = np.asarray(D, dtype=np.float32)
    R = np.asarray(R, dtype=np.float32)
    if negate:
        R = -R
    ok = np.isfinite(D) & np.isfinite(R)
    return np.where(ok, D, np.float32(np.nan)), np.where(ok, R, np.float32(np.nan))


def _np_prep_ref(D, R, negate):
    D = np.asarray(D, dtype=np.float32)
    R = np.asarray(R, dtype=np.float32)
    if negate:
        R = -R
    with np.errstate(invalid="ignore"):
        okd = np.isfinite(D) & (D > 0)
    return (np.where(okd, D, np.float32(np.nan)),
            np.where(np.isfinite(R), R, np.float32(np.nan)))


def _pair_slices(H, W, di, dj):
    """(p-slice, q-slice) for offset (di, dj): the pixels p with p + (di, dj) inside."""
    i0, i1 = max(0, -di), min(H, H - di)
    j0, j1 = max(0, -dj), min(W, W - dj)
    if i1 <= i0 or j1 <= j0:
        return None
    return (slice(i0, i1), slice(j0, j1)), (slice(i0 + di, i1 + di), slice(j0 + dj, j1 + dj))


def _np_gamma_rows_pairs(D, R, odi, odj):
    H, W = D.shape
    accR = np.zeros((H, W), np.float32)
    accD = np.zeros((H, W), np.float32)
    z = np.float32(0)
    for di, dj in zip(odi.tolist(), odj.tolist()):
        s = _pair_slices(H, W, di, dj)
        if s is None:
            continue
        p, q = s
        adr = np.abs(R[p] - R[q])
        add = np.abs(D[p] - D[q])
        with np.errstate(invalid="ignore"):
            accR[p] += np.where(adr > z, adr, z)   # NaN (invalid pair) -> 0
            accD[p] += np.where(add > z, add, z)
    rows = lambda a: np.cumsum(a.astype(np.float64), axis=1)[:, -1]  # sequential per row
    return rows(accR), rows(accD)


def _np_gamma_rows_clamped(D0, R, odi, odj):
    H, W = D0.shape
    g = int(max(np.abs(odi).max(initial=0), np.abs(odj).max(initial=0)))
    Rp = np.pad(R, g, mode="edge")
    Dp = np.pad(D0, g, mode="edge")
    accR = np.zeros((H, W), np.float64)
    accD = np.zeros((H, W), np.float64)
    cnt = np.zeros((H, W), np.int64)
    for di, dj in zip(odi.tolist(), odj.tolist()):
        rq = Rp[g + di:g + di + H, g + dj:g + dj + W]
        dq = Dp[g + di:g + di + H, g + dj:g + dj + W]
        dr = rq - R
        dd = dq - D0
        okr = dr == dr
        accR += np.where(okr, np.abs(dr), np.float32(0)).astype(np.float64)
        cnt += okr
        accD += np.abs(dd).astype(np.float64)
    rows = lambda a: np.cumsum(a, axis=1)[:, -1]
    return rows(accR), rows(accD), cnt.sum(axis=1).astype(np.float64), np.full(H, float(len(odi) * W))


def _np_paper_vote(dr, dd, g_lo, g_hi, mild, jump, printed):
    z = np.float32(0)
    adr, add = np.abs(dr), np.abs(dd)
    rc = (dr * dd) >= z  # the paper's Θ(dR·dD), float32 product
    stable, disc = adr <= g_lo, adr >= g_hi
    if printed:
        vc = (~disc | (add <= jump)) & (~stable | (add >= mild))
    else:
        vc = (~stable | (add <= mild)) & (~disc | (add >= jump))
    return rc & vc


def _np_paper_pairs(D, R, odi, odj, g_lo, g_hi, mild, jump, printed, weights=None):
    """For each in-image offset: slices (p, q) of the pairs, their validity and their vote
    (``ok & F_RC & F_VC``), and the offset's weight (None without ``weights``)."""
    H, W = D.shape
    ws = weights.tolist() if weights is not None else [None] * len(odi)
    for di, dj, w in zip(odi.tolist(), odj.tolist(), ws):
        s = _pair_slices(H, W, di, dj)
        if s is None:
            continue
        p, q = s
        dr = R[p] - R[q]
        dd = D[p] - D[q]
        ok = (dr == dr) & (dd == dd)
        yield p, q, ok, ok & _np_paper_vote(dr, dd, g_lo, g_hi, mild, jump, printed), w


def _np_paper_counts(D, R, odi, odj, g_lo, g_hi, mild, jump, printed):
    H, W = D.shape
    votes = np.zeros((H, W), np.int32)
    m = np.zeros((H, W), np.int32)
    for p, q, ok, v, _ in _np_paper_pairs(D, R, odi, odj, g_lo, g_hi, mild, jump, printed):
        votes[p] += v
        votes[q] += v
        m[p] += ok
        m[q] += ok
    return votes, m


def _np_conf_from_counts(D, votes, m, count_centre):
    bad = (D != D) | (m == 0)
    num = votes.astype(np.float32)
    den = m.astype(np.float32)
    if count_centre:
        num, den = num + np.float32(1), den + np.float32(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = num / den
    return np.where(bad, np.float32(0), c).astype(np.float32)


def _np_gather(D, R, tdi, tdj, tw, wc, g_lo, g_hi, mild, jump, printed):
    H, W = D.shape
    den = np.full((H, W), wc, np.float64)
    num = np.full((H, W), wc, np.float64)
    for p, _, ok, good, w in _np_paper_pairs(D, R, tdi, tdj, g_lo, g_hi, mild, jump, printed, tw):
        num[p] += np.where(good, w, 0.0)
        den[p] += np.where(ok, w, 0.0)
    bad = (D != D) | (den == 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = num / den
    return np.where(bad, np.float32(0), c.astype(np.float32)).astype(np.float32)


def ref_weights_1d(radius: int, weights: str, spatial_sigma: float) -> np.ndarray:
    """1-D factor of the reference tap weights: ``exp(-a²/σs²)`` (or 1), float64 (2r+1,)."""
    a = np.arange(-radius, radius + 1, dtype=np.float64)
    if weights == "uniform":
        return np.ones_like(a)
    return np.exp(-(a * a) / float(spatial_sigma) ** 2)


def ref_weights_int(radius, dilation, weights, spatial_sigma):
    """Forward offsets (di, dj), integer weights round(w1[a]·w1[b]·2**shift) (int32) and shift.

    ``shift = 30 − ceil(log2(taps))`` so that any sum over a window fits in int32 (exact);
    for 13×13 taps shift = 22, i.e. each weight is rounded to a multiple of 2**-22 (error at most
    2**-23, the centre weight being 1). The confidence then moves by less than
    168·2**-23 / Σw ≈ 2e-7 (measured: ≤ 6e-8, one float32 ulp at 1, against 2**-52 weights).
    """
    taps = (2 * radius + 1) ** 2
    shift = 30 - int(math.ceil(math.log2(taps)))
    if shift < 8:
        raise ConfigError(f"ddcv-ref: radius {radius} is too large for the integer weight sums")
    w1 = ref_weights_1d(radius, weights, spatial_sigma)
    odi, odj = window_offsets(radius, dilation, forward=True)
    w = w1[odi // dilation + radius] * w1[odj // dilation + radius]
    return odi, odj, np.round(w * 2.0 ** shift).astype(np.int32), shift


def _np_ref_den(D, R, w1, radius, dilation):
    H, W = D.shape
    v = ((D == D) & (R == R)).astype(np.float64)
    hs = np.zeros((H, W), np.float64)
    for b in range(-radius, radius + 1):
        s = _pair_slices(H, W, 0, b * dilation)
        if s is not None:
            hs[s[0]] += w1[b + radius] * v[s[1]]
    den = np.zeros((H, W), np.float64)
    for a in range(-radius, radius + 1):
        s = _pair_slices(H, W, a * dilation, 0)
        if s is not None:
            den[s[0]] += w1[a + radius] * hs[s[1]]
    return den


def _np_ref_conf(D, R, den, odi, odj, wq, scale, t_dir, t_jump, t_stable, flat_px, jump_px):
    H, W = D.shape
    num = np.zeros((H, W), np.int64)
    z = np.float32(0)
    for di, dj, w in zip(odi.tolist(), odj.tolist(), wq.tolist()):
        s = _pair_slices(H, W, di, dj)
        if s is None:
            continue
        p, q = s
        dr = R[q] - R[p]
        dd = D[q] - D[p]
        adr, add = np.abs(dr), np.abs(dd)
        with np.errstate(invalid="ignore"):
            bad = ((((dr > t_dir) & (dd < z)) | ((dr < -t_dir) & (dd > z)))
                   | ((adr > t_jump) & (add < flat_px)) | ((adr < t_stable) & (add > jump_px)))
        inc = np.where(bad, np.int64(w), np.int64(0))
        num[p] += inc
        num[q] += inc
    invalid = (D != D) | (R != R) | (den <= 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (1.0 - (num.astype(np.float64) * scale) / den).astype(np.float32)
    return np.where(invalid, np.float32(0), c).astype(np.float32)


# --------------------------------------------------------------------------------------------
# backend dispatch
# --------------------------------------------------------------------------------------------
def _impl(backend):
    if backend == "numpy":
        return dict(prep_paper=_np_prep_paper, prep_ref=_np_prep_ref,
                    gamma_clamped=_np_gamma_rows_clamped, gather=_np_gather)
    from . import ddcv_kernel as K

    def prep(fn):
        def run(D, R, negate):
            return fn(D, R, bool(negate))
        return run

    return dict(prep_paper=prep(K.prep_paper), prep_ref=prep(K.prep_ref),
                gamma_clamped=K.gamma_rows_clamped, gather=K.gather_weighted)


def _kernel_ready(a):
    """C-contiguous float32 view/copy (no copy for the common case), so that each numba kernel
    has a single signature to compile; float64 -> float32 rounds to nearest like NumPy."""
    return np.ascontiguousarray(a, dtype=np.float32)


# --------------------------------------------------------------------------------------------
# public plain-array API
# --------------------------------------------------------------------------------------------
def ddcv_confidence(disp, rel, *, radius: int = 5, dilation: int = 1, sigma: float = 2.0,
                    vc: str = "prose", stable_scale: float = 1.0, jump_scale: Optional[float] = None,
                    mild_px: Optional[float] = None, jump_px: float = 1.0,
                    weights: str = "uniform", spatial_sigma: float = 10.0,
                    gamma: Optional[float] = None, gamma_radius: Optional[int] = None,
                    count_centre: bool = False, prior_orientation: str = "closer",
                    backend: str = "numba", return_gamma: bool = False):
    """DDCV, variant *paper* (see the module docstring for the exact definition).

    disp: (H, W) disparity in pixels, NaN/inf = invalid. rel: (H, W) relative depth, larger =
    closer (``prior_orientation="farther"`` negates it). Any real dtype and memory layout.
    radius / dilation: window half-size in taps and tap spacing in pixels (5 / 1 → 11×11).
    sigma: the paper's σ (= 2). Stable pairs: ``|dR| <= gamma*stable_scale`` must have
    ``|dD| <= mild_px`` (default sigma); discontinuous pairs: ``|dR| >= gamma*jump_scale``
    (default sigma) must have ``|dD| >= jump_px`` (1 px). vc: "prose" | "as-printed".
    weights: "uniform" (paper) | "gaussian" (``exp(-(a²+b²)/spatial_sigma²)``, tap units).
    gamma: fix the global scale instead of estimating it; gamma_radius: estimate it over a
    dilation-1 window of this radius instead of the vote window. count_centre: add the centre
    as one positive vote. Returns float32 (H, W) in [0, 1] (and gamma if ``return_gamma``).
    """
    _check_choice("backend", backend, _BACKENDS)
    _check_choice("vc", vc, _VC)
    _check_choice("prior_orientation", prior_orientation, _ORIENT)
    _check_choice("weights", weights, _WEIGHTS)
    radius = _check_int("radius", radius, 1)
    if radius > 127:
        raise ConfigError(f"ddcv: radius {radius} is too large (at most 127: 16-bit vote counts)")
    dilation = _check_int("dilation", dilation, 1)
    sigma = _check_pos("sigma", sigma)
    stable_scale = _check_pos("stable_scale", stable_scale, allow_zero=True)
    jump_scale = sigma if jump_scale is None else _check_pos("jump_scale", jump_scale, allow_zero=True)
    mild_px = sigma if mild_px is None else _check_pos("mild_px", mild_px, allow_zero=True)
    jump_px = _check_pos("jump_px", jump_px, allow_zero=True)
    if weights == "gaussian":
        spatial_sigma = _check_pos("spatial_sigma", spatial_sigma)
    if gamma is not None:
        gamma = _check_pos("gamma", gamma, allow_zero=True)
    if gamma_radius is not None:
        gamma_radius = _check_int("gamma_radius", gamma_radius, 1)

    D, R = _as_maps(disp, rel, "ddcv")
    H, W = D.shape
    if H == 0 or W == 0:
        out = np.zeros((H, W), np.float32)
        return (out, float("nan")) if return_gamma else out
    f = _impl(backend)
    if backend != "numpy":
        D, R = _kernel_ready(D), _kernel_ready(R)
    gr, gd = (radius, dilation) if gamma_radius is None else (gamma_radius, 1)
    godi, godj = window_offsets(gr, gd, forward=True)
    odi, odj = window_offsets(radius, dilation, forward=True)
    f32 = np.float32
    printed = vc == "as-printed"
    uniform = weights == "uniform"
    if backend == "numba" and uniform and _simd_ok(radius * dilation, gr * gd):
        out, gamma = _paper_simd(D, R, prior_orientation == "farther", radius, dilation, godi,
                                 godj, odi, odj, gamma, stable_scale, jump_scale, mild_px, jump_px,
                                 printed, bool(count_centre))
        return (out, gamma) if return_gamma else out
    D, R = f["prep_paper"](D, R, prior_orientation == "farther")
    if backend != "numpy":
        from . import ddcv_kernel as K

        # 4 parallel passes: prep, gamma sums + column counts, votes, merge + m + C
        rowsR, rowsD, col = K.gamma_rows_pairs(D, R, godi, godj, radius, dilation, gamma is None)
    else:
        rowsR, rowsD = _np_gamma_rows_pairs(D, R, godi, godj) if gamma is None else (None, None)
    if gamma is None:
        gamma = gamma_from_sums(float(np.sum(rowsR)), float(np.sum(rowsD)))
    g_lo, g_hi = f32(gamma * stable_scale), f32(gamma * jump_scale)
    if uniform and backend != "numpy":
        out = K.paper_conf_sym(D, R, col, odi, odj, radius, dilation, g_lo, g_hi, f32(mild_px),
                               f32(jump_px), printed, bool(count_centre), _nblocks(H))
    elif uniform:
        votes, m = _np_paper_counts(D, R, odi, odj, g_lo, g_hi, f32(mild_px), f32(jump_px), printed)
        out = _np_conf_from_counts(D, votes, m, bool(count_centre))
    else:
        tdi, tdj = window_offsets(radius, dilation)
        tw = tap_weights(radius, weights, spatial_sigma)
        wc = 1.0 if count_centre else 0.0
        out = f["gather"](D, R, tdi, tdj, tw, wc, g_lo, g_hi, f32(mild_px), f32(jump_px), printed)
    return (out, gamma) if return_gamma else out


def _simd_ok(reach: int, gamma_reach: int) -> bool:
    """The explicit-SIMD kernels handle vote windows reaching at most SIMD_VOTE_REACH pixels
    and gamma windows reaching at most SIMD_PAD pixels (larger windows: ``numba-auto``)."""
    from .ddcv_kernel import SIMD_PAD, SIMD_VOTE_REACH

    return reach <= SIMD_VOTE_REACH and gamma_reach <= SIMD_PAD


def _paper_simd(D, R, negate, radius, dilation, godi, godj, odi, odj, gamma, stable_scale,
                jump_scale, mild_px, jump_px, printed, count_centre):
    """Paper variant, uniform weights, on the explicit-SIMD kernels (``ddcv_kernel.ir_*``):
    NaN-padded prep, gamma sums, row sums + column counts, votes, merge + m + C. Same numbers
    as the NumPy reference (see the kernels' notes). Returns (conf, gamma)."""
    import numba

    from . import ddcv_kernel as K

    H, W = D.shape
    reach = max(radius * dilation, int(godi.max(initial=0)))
    threads = numba.get_num_threads()
    nblocks = _nblocks(H)
    Dp, Rp = K.simd_prep(D, R, bool(negate), reach, threads, nblocks)
    if gamma is None:
        rowsR, rowsD = K.simd_gamma(Dp, Rp, H, tuple(zip(godi.tolist(), godj.tolist())), threads, nblocks)
        gamma = gamma_from_sums(float(np.sum(rowsR)), float(np.sum(rowsD)))
    f32 = np.float32
    th = (f32(gamma * stable_scale), f32(gamma * jump_scale), f32(mild_px), f32(jump_px))
    buf, rows_per = K.simd_votes(Dp, Rp, H, tuple(zip(odi.tolist(), odj.tolist())), th, printed,
                                 threads, nblocks)
    out = K.simd_merge(buf, rows_per, Dp, H, W, radius, dilation, count_centre, threads, nblocks)
    return out, gamma


def ddcv_ref_confidence(disp, rel, right=None, *, radius: int = 6, dilation: int = 4,
                        direction_factor: float = 0.67, jump_factor: float = 2.0,
                        stable_factor: float = 1.0, flat_px: float = 1.0, jump_px: float = 2.0,
                        weights: str = "gaussian", spatial_sigma: float = 10.0,
                        gamma: Optional[float] = None, gamma_radius: int = 1,
                        lr_check: bool = True, lr_quantile: float = 0.85,
                        prior_orientation: str = "closer", backend: str = "numba",
                        return_gamma: bool = False):
    """DDCV, variant *reference* (the authors' code; see the module docstring).

    disp: (H, W) left disparity in pixels (valid where finite and > 0); rel: (H, W) relative
    depth (larger = closer unless ``prior_orientation="farther"``); right: optional right-view
    disparity (H, W), used when ``lr_check``. radius / dilation: 6 / 4 (13×13 taps over 49×49
    px). A neighbour votes against when ``|dR| > direction_factor·γ`` with opposite signs,
    ``|dR| > jump_factor·γ`` and ``|dD| < flat_px``, or ``|dR| < stable_factor·γ`` and
    ``|dD| > jump_px``. weights: "gaussian" (σs = ``spatial_sigma`` taps) | "uniform".
    gamma: fix instead of estimating; gamma_radius: window of the gamma means (1 → 3×3).
    lr_quantile: left-right threshold quantile. Returns float32 (H, W) in [0, 1].
    """
    _check_choice("backend", backend, _BACKENDS)
    _check_choice("prior_orientation", prior_orientation, _ORIENT)
    _check_choice("weights", weights, _WEIGHTS)
    radius = _check_int("radius", radius, 1)
    dilation = _check_int("dilation", dilation, 1)
    gamma_radius = _check_int("gamma_radius", gamma_radius, 1)
    vals = {n: _check_pos(n, v, allow_zero=True) for n, v in
            dict(direction_factor=direction_factor, jump_factor=jump_factor,
                 stable_factor=stable_factor, flat_px=flat_px, jump_px=jump_px).items()}
    if weights == "gaussian":
        spatial_sigma = _check_pos("spatial_sigma", spatial_sigma)
    if gamma is not None:
        gamma = _check_pos("gamma", gamma, allow_zero=True)
    lr_quantile = float(lr_quantile)
    if not 0.0 <= lr_quantile <= 1.0:
        raise ConfigError(f"ddcv-ref: lr_quantile must be in [0, 1], got {lr_quantile}")

    D, R = _as_maps(disp, rel, "ddcv-ref")
    if right is not None and lr_check:
        right = np.asarray(right)
        if right.shape != D.shape:
            raise InputError(f"ddcv-ref: right disparity shape {right.shape} differs from "
                             f"left disparity shape {D.shape}")
    H, W = D.shape
    if H == 0 or W == 0:
        out = np.zeros((H, W), np.float32)
        return (out, float("nan")) if return_gamma else out
    f = _impl(backend)
    if backend == "numba":
        D, R = _kernel_ready(D), _kernel_ready(R)
    D, R = f["prep_ref"](D, R, prior_orientation == "farther")

    if gamma is None:
        odi, odj = window_offsets(gamma_radius, 1)
        odi, odj = np.concatenate([odi, [0]]), np.concatenate([odj, [0]])  # all 9 taps, as the code
        D0 = np.where(D == D, D, np.float32(0))
        rR, rD, nR, nD = f["gamma_clamped"](D0, R, odi, odj)
        sR, sD, cR, cD = (float(np.sum(x)) for x in (rR, rD, nR, nD))
        gamma = gamma_from_sums(sR / cR if cR > 0 else 0.0, sD / cD if cD > 0 else 0.0)

    f32 = np.float32
    w1 = ref_weights_1d(radius, weights, spatial_sigma)
    odi, odj, wq, shift = ref_weights_int(radius, dilation, weights, spatial_sigma)
    th = (f32(vals["direction_factor"] * gamma), f32(vals["jump_factor"] * gamma),
          f32(vals["stable_factor"] * gamma), f32(vals["flat_px"]), f32(vals["jump_px"]))
    scale = 2.0 ** -shift
    if backend == "numba":
        from . import ddcv_kernel as K

        den = K.ref_den(D, R, w1, radius, dilation)
        out = K.ref_conf_sym(D, R, den, odi, odj, wq, scale, *th, _nblocks(H))
    else:
        den = _np_ref_den(D, R, w1, radius, dilation)
        out = _np_ref_conf(D, R, den, odi, odj, wq, scale, *th)
    if right is not None and lr_check:
        out[lr_unconfident(D, right, lr_quantile, backend=backend)] = np.float32(0)  # own array
    return (out, gamma) if return_gamma else out


def warp_right_to_left(disp_left, disp_right):
    """The authors' ``tensor_warp``: bilinear sample of D_R at ``x − D_L·(W−1)/W``, 0 outside.

    Invalid (NaN / <= 0) disparities count as 0, as in the authors' maps. float32 (H, W).
    """
    DL = np.nan_to_num(np.asarray(disp_left, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    DR = np.nan_to_num(np.asarray(disp_right, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    DL, DR = np.maximum(DL, 0.0), np.maximum(DR, 0.0)
    H, W = DL.shape
    xs = np.arange(W)[None, :] - DL * ((W - 1) / W)
    x0 = np.floor(xs)
    a = xs - x0
    x0 = x0.astype(np.int64)
    rows = np.arange(H)[:, None]

    def sample(x):
        inside = (x >= 0) & (x <= W - 1)
        return np.where(inside, DR[rows, np.clip(x, 0, W - 1)], 0.0)

    return (sample(x0) * (1 - a) + sample(x0 + 1) * a).astype(np.float32)


def lr_unconfident(disp_left, disp_right, quantile: float = 0.85, backend: str = "numba") -> np.ndarray:
    """bool (H, W): valid left pixels whose |D_L − warp(D_R)| exceeds the ``quantile`` of it.

    The quantile (linear interpolation, as ``torch.quantile``) is taken over the valid left
    pixels (the authors' maps are dense, where this is the whole map) with ``np.quantile``
    (a selection, ``np.partition``, not a sort). ``backend="numba"`` fuses the warp and the
    difference in one compiled pass (``ddcv_kernel.lr_warp_diff``, the same float64
    operations as :func:`warp_right_to_left`, so the same mask); ``"numpy"`` is the plain
    reference.
    """
    _check_choice("backend", backend, _BACKENDS)
    if backend != "numpy":
        from . import ddcv_kernel as K

        DL = np.asarray(disp_left)
        DL = np.ascontiguousarray(DL, np.float32)  # the reference warps the float32 map too
        DR = np.asarray(disp_right)
        DR = DR if DR.dtype in (np.float32, np.float64) else DR.astype(np.float64)
        diff, valid = K.lr_warp_diff(DL, np.ascontiguousarray(DR), DL)
    else:
        DL = np.asarray(disp_left, np.float32)
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(DL) & (DL > 0)
        diff = None
    if not valid.any():
        return np.zeros(valid.shape, bool)
    if diff is None:
        diff = np.abs(warp_right_to_left(DL, disp_right) - np.where(valid, DL, np.float32(0)))
        thr = np.quantile(diff[valid], quantile)
    else:
        thr = quantile_nonneg(diff, valid, quantile)
    return valid & (diff > thr)


def quantile_nonneg(x: np.ndarray, valid: np.ndarray, q: float):
    """``np.quantile(x[valid], q)`` (method "linear", scalar q) of a non-negative float32 map,
    bitwise as NumPy computes it, by an exact two-pass radix selection
    (``ddcv_kernel.nonneg_hist`` / ``nonneg_select``) instead of a partition of a copy: the
    two order statistics NumPy's partition finds, then NumPy's own interpolation arithmetic
    (``numpy.lib._function_base_impl._lerp`` on float32 scalars with a Python-float weight)."""
    from . import ddcv_kernel as K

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


# --------------------------------------------------------------------------------------------
# registration
# --------------------------------------------------------------------------------------------
_PROV = ("Liu et al., 'Integrating Disparity Confidence Estimation into Relative Depth "
         "Prior-Guided Unsupervised Stereo Matching', IEEE TCSVT; code: CwLiuzzZ/Un-ViTAStereo")


@register_method("ddcv", family="prior-guided", needs={"disparity", "reldepth"},
                 higher_is_better=True, provenance=_PROV + " (paper variant)")
def ddcv(inputs, radius: int = 5, dilation: int = 1, sigma: float = 2.0, vc: str = "prose",
         stable_scale: float = 1.0, jump_scale: Optional[float] = None,
         mild_px: Optional[float] = None, jump_px: float = 1.0, weights: str = "uniform",
         spatial_sigma: float = 10.0, gamma: Optional[float] = None,
         gamma_radius: Optional[int] = None, count_centre: bool = False,
         prior_orientation: str = "closer", backend: str = "numba"):
    """DDCV (paper variant): share of 11×11 neighbours whose disparity step agrees with the relative-depth prior."""
    return ddcv_confidence(inputs.disparity, inputs.reldepth, radius=radius, dilation=dilation,
                           sigma=sigma, vc=vc, stable_scale=stable_scale, jump_scale=jump_scale,
                           mild_px=mild_px, jump_px=jump_px, weights=weights,
                           spatial_sigma=spatial_sigma, gamma=gamma, gamma_radius=gamma_radius,
                           count_centre=count_centre, prior_orientation=prior_orientation,
                           backend=backend)


@register_method("ddcv-ref", family="prior-guided", needs={"disparity", "reldepth"},
                 optional_needs={"right_disparity"},  # its left-right step runs when the input has a right view
                 higher_is_better=True, provenance=_PROV + " (LoRa_Window_Vote_test, reference variant)")
def ddcv_ref(inputs, radius: int = 6, dilation: int = 4, direction_factor: float = 0.67,
             jump_factor: float = 2.0, stable_factor: float = 1.0, flat_px: float = 1.0,
             jump_px: float = 2.0, weights: str = "gaussian", spatial_sigma: float = 10.0,
             gamma: Optional[float] = None, gamma_radius: int = 1, lr_check: bool = True,
             lr_quantile: float = 0.85, prior_orientation: str = "closer", backend: str = "numba"):
    """DDCV (authors' code variant): Gaussian-weighted 13×13 dilated vote, optional left-right check."""
    return ddcv_ref_confidence(inputs.disparity, inputs.reldepth, inputs.right_disparity,
                               radius=radius, dilation=dilation, direction_factor=direction_factor,
                               jump_factor=jump_factor, stable_factor=stable_factor,
                               flat_px=flat_px, jump_px=jump_px, weights=weights,
                               spatial_sigma=spatial_sigma, gamma=gamma, gamma_radius=gamma_radius,
                               lr_check=lr_check, lr_quantile=lr_quantile,
                               prior_orientation=prior_orientation, backend=backend)
