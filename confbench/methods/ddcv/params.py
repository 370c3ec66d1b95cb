"""DDCV parameters shared by every backend: validation, window offsets, tap weights, gamma.

Conventions: offsets (di, dj) are in pixels, row-major (di down, dj right), the centre
excluded; ``forward`` keeps one offset of each ± pair (di > 0, or di == 0 and dj > 0), which
is how the symmetric kernels evaluate each unordered pair once. Weights are float64 (tap
units: ``exp(-(a² + b²)/σs²)`` for taps a, b). gamma is the global scale of the relative
depth per pixel of disparity (R units per px).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from ...errors import ConfigError, InputError

#: every ``backend=`` value: "numba" = the fastest bitwise-equal compiled backend for this host
#: (:mod:`.dispatch`), the explicit-SIMD LLVM IR kernels for AVX-512 / AVX2 hosts, the portable
#: auto-vectorised numba kernels, the plain NumPy reference
BACKENDS = ("numba", "simd-avx512", "simd-avx2", "numba-auto", "numpy")
VC = ("prose", "as-printed")
ORIENT = ("closer", "farther")
WEIGHTS = ("uniform", "gaussian")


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


def check_choice(name, value, choices):
    if value not in choices:
        raise ConfigError(f"ddcv: {name}={value!r} is not one of {choices}")


def check_int(name, value, lo):
    if isinstance(value, bool) or int(value) != value or value < lo:
        raise ConfigError(f"ddcv: {name} must be an integer >= {lo}, got {value!r}")
    return int(value)


def check_pos(name, value, allow_zero=False):
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ConfigError(f"ddcv: {name} must be a finite number {'>=' if allow_zero else '>'} 0, got {value!r}")
    return v


def as_maps(disp, rel, what: str):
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


def gamma_from_sums(sR: float, sD: float) -> float:
    """gamma = sR / sD; sD == 0 → inf (or 1 when sR == 0 too / nothing to compare)."""
    if not (sD > 0):
        return math.inf if sR > 0 else 1.0
    return sR / sD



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


def kernel_ready(a):
    """C-contiguous float32 view/copy (no copy for the common case), so that each numba kernel
    has a single signature to compile; float64 -> float32 rounds to nearest like NumPy."""
    return np.ascontiguousarray(a, dtype=np.float32)



@dataclass(frozen=True)
class PaperSpec:
    """Resolved parameters of the paper variant (see :func:`paper_spec`).

    Offsets: ``odi/odj`` the forward vote window, ``godi/godj`` the forward gamma window
    (pixels). Thresholds in R units (``stable_scale``/``jump_scale`` times gamma) and pixels
    (``mild_px``/``jump_px``). ``gamma`` is None when estimated from the maps."""
    radius: int
    dilation: int
    gamma_reach: int
    odi: np.ndarray
    odj: np.ndarray
    godi: np.ndarray
    godj: np.ndarray
    stable_scale: float
    jump_scale: float
    mild_px: float
    jump_px: float
    printed: bool
    weights: str
    spatial_sigma: float
    count_centre: bool
    negate: bool
    gamma: Optional[float]

    @property
    def reach(self) -> int:
        """Vote window reach in pixels (radius · dilation)."""
        return self.radius * self.dilation

    def thresholds(self, gamma: float):
        """(g_lo, g_hi, mild, jump) as float32, the kernels' comparison operands."""
        f32 = np.float32
        return (f32(gamma * self.stable_scale), f32(gamma * self.jump_scale), f32(self.mild_px),
                f32(self.jump_px))

    def forward_pairs(self, gamma_window: bool = False):
        """The forward offsets as a tuple of (di, dj) int tuples (the IR kernels' key)."""
        di, dj = (self.godi, self.godj) if gamma_window else (self.odi, self.odj)
        return tuple(zip(di.tolist(), dj.tolist()))


def paper_spec(radius=5, dilation=1, sigma=2.0, vc="prose", stable_scale=1.0, jump_scale=None,
               mild_px=None, jump_px=1.0, weights="uniform", spatial_sigma=10.0, gamma=None,
               gamma_radius=None, count_centre=False, prior_orientation="closer") -> PaperSpec:
    """Validate the paper variant's parameters (``ConfigError`` naming the bad one) and
    resolve the defaults (``jump_scale``/``mild_px`` = sigma, gamma window = vote window)."""
    check_choice("vc", vc, VC)
    check_choice("prior_orientation", prior_orientation, ORIENT)
    check_choice("weights", weights, WEIGHTS)
    radius = check_int("radius", radius, 1)
    if radius > 127:
        raise ConfigError(f"ddcv: radius {radius} is too large (at most 127: 16-bit vote counts)")
    dilation = check_int("dilation", dilation, 1)
    sigma = check_pos("sigma", sigma)
    stable_scale = check_pos("stable_scale", stable_scale, allow_zero=True)
    jump_scale = sigma if jump_scale is None else check_pos("jump_scale", jump_scale, allow_zero=True)
    mild_px = sigma if mild_px is None else check_pos("mild_px", mild_px, allow_zero=True)
    jump_px = check_pos("jump_px", jump_px, allow_zero=True)
    if weights == "gaussian":
        spatial_sigma = check_pos("spatial_sigma", spatial_sigma)
    if gamma is not None:
        gamma = check_pos("gamma", gamma, allow_zero=True)
    if gamma_radius is not None:
        gamma_radius = check_int("gamma_radius", gamma_radius, 1)
    gr, gd = (radius, dilation) if gamma_radius is None else (gamma_radius, 1)
    godi, godj = window_offsets(gr, gd, forward=True)
    odi, odj = window_offsets(radius, dilation, forward=True)
    return PaperSpec(radius, dilation, gr * gd, odi, odj, godi, godj, stable_scale, jump_scale,
                     mild_px, jump_px, vc == "as-printed", weights, float(spatial_sigma),
                     bool(count_centre), prior_orientation == "farther", gamma)
