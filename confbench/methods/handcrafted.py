"""Classic hand-crafted confidence measures computed from the disparity map.

No cost volume is needed: every measure here reads the predicted (left)
disparity, and a few also the right disparity or the left image.  They are
the disparity-domain measures reviewed by Hu & Mordohai, "A quantitative
evaluation of confidence measures for stereo vision", PAMI 2012, and by
Poggi, Tosi & Mattoccia, "Quantitative evaluation of confidence measures in
a machine learning world", ICCV 2017 (and the C++ toolkit released with it),
plus the features of Haeusler et al. (CVPR 2013) and Spyropoulos et al.
(CVPR 2014) that they list.

Conventions shared by every measure
-----------------------------------
* Input disparity: float (H, W) in pixels, positive, NaN (or any non-finite
  value) = invalid.  Right disparity (``lrc``): same, in right-image
  coordinates, a right pixel ``x_r`` matching left pixel ``x_r + d_R``.
  Left image (``dte``, ``tex``): uint8 (H, W, 3) RGB or (H, W) grey.
* Output: float32 (H, W), **higher = more confident** for every measure
  here (uncertainties such as a variance are negated), so all are
  registered with ``higher_is_better=True``.
* Invalid centre pixel -> NaN, which confbench ranks as the least confident
  value (see :mod:`confbench.methods.base`).  Measures with an undefined
  value for a valid pixel (``lrc`` whose match leaves the right image or
  lands on an invalid right disparity) also give NaN.
* Windows are square, (2r+1) x (2r+1) with ``radius=r`` (default 5, i.e.
  11 x 11 as in the reference toolkit), clipped to the image: neighbours
  outside the image and invalid neighbours are left out of every window
  statistic (no padding values enter any result).
* Distances are Euclidean, in pixels.

The array-level functions (``disparity_agreement`` ...) take plain arrays;
the registered methods (``da`` ...) take :class:`~confbench.frame.Inputs`.
"""
from __future__ import annotations

import math
from typing import Optional

import cv2
import numpy as np

from ..errors import ConfigError, InputError
from . import handcrafted_kernels as _k
from .checks import grey_image, nonneg

FAMILY = "hand-crafted"
_HM = "Hu & Mordohai, PAMI 2012"
_PTM = "Poggi, Tosi & Mattoccia, ICCV 2017 (and its C++ confidence toolkit)"

__all__ = [
    "disparity_agreement", "disparity_scattering", "median_deviation", "median_binary",
    "disparity_variance", "centre_deviation", "gradient_magnitude", "distance_to_discontinuity",
    "distance_to_border", "distance_to_left_border", "left_right_consistency",
    "uniqueness_disparity", "distance_to_edges", "disparity_range", "image_texture",
    "window_median", "discontinuity_mask", "HANDCRAFTED_METHODS",
]


# --------------------------------------------------------------------------- helpers

def _as_disp(disp, name: str = "disparity") -> np.ndarray:
    a = np.asarray(disp)
    if a.ndim != 2 or a.size == 0:
        raise InputError(f"{name}: expected a non-empty 2-D (H, W) disparity map, got shape {a.shape}")
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise InputError(f"{name}: expected a float disparity map (NaN = invalid), got dtype {a.dtype}")
    return np.ascontiguousarray(a, dtype=np.float32)


def _radius(radius) -> int:
    if isinstance(radius, bool) or not isinstance(radius, (int, np.integer)) or radius < 1:
        raise ConfigError(f"window radius must be an integer >= 1 (window (2r+1)x(2r+1)), got {radius!r}")
    return int(radius)



def _finish(conf: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """float32 output with NaN at invalid centres."""
    out = np.asarray(conf, dtype=np.float32).copy()
    out[~valid] = np.nan
    return out


def _box_sum(a: np.ndarray, r: int) -> np.ndarray:
    """Sum of ``a`` over the (2r+1)^2 window clipped to the image (float64)."""
    k = 2 * r + 1
    return cv2.boxFilter(np.asarray(a, np.float64), cv2.CV_64F, (k, k), normalize=False,
                         borderType=cv2.BORDER_CONSTANT)


def _window_moments(disp: np.ndarray, r: int):
    """(valid, n, S1, S2, shift): count, sum and sum of squares of ``d - shift`` over valid window pixels."""
    valid = np.isfinite(disp)
    shift = float(np.mean(disp[valid], dtype=np.float64)) if valid.any() else 0.0
    v = np.where(valid, disp.astype(np.float64) - shift, 0.0)
    return valid, _box_sum(valid, r), _box_sum(v, r), _box_sum(v * v, r), shift



def _distance_to(mask: np.ndarray) -> np.ndarray:
    """Euclidean distance (px, float32) of every pixel to the nearest True pixel of ``mask``.

    Exact Euclidean distance transform (scipy), identical for any thread
    count.  Without any True pixel the distance is ``hypot(H, W)``, more than
    any in-image distance.
    """
    H, W = mask.shape
    if not mask.any():
        return np.full((H, W), math.hypot(H, W), np.float32)
    # scipy's exact EDT: OpenCV's precise transform differs (~1e-6) with its thread count,
    # which would make serial and parallel runs disagree in the last digits.
    from scipy.ndimage import distance_transform_edt

    return distance_transform_edt(~mask).astype(np.float32)


def _saturate(a: np.ndarray, saturate) -> np.ndarray:
    if saturate is None:
        return a
    return np.minimum(a, nonneg(saturate, "saturate"))


# --------------------------------------------------------------------------- window statistics

def disparity_agreement(disp, radius: int = 5, tol: float = 1.0) -> np.ndarray:
    """DA: share of the valid window neighbours whose disparity is within ``tol`` px of the centre's.

    ``DA(p) = #{q in N(p) \\ {p} valid : |d_q - d_p| <= tol} / #{q in N(p) \\ {p} valid}``
    in [0, 1]; 0 when p has no valid neighbour.  Higher = more confident.
    Source: Poggi et al. ICCV 2017 (DA), tolerance 1 px.
    """
    d = _as_disp(disp)
    r = _radius(radius)
    valid = np.isfinite(d)
    agree = _k.agreement_counts(d, r, nonneg(tol, "tol"))
    n = np.rint(_box_sum(valid, r)) - 1  # valid neighbours, centre excluded
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(n > 0, agree / np.maximum(n, 1), 0.0)
    return _finish(share, valid)


def disparity_scattering(disp, radius: int = 5) -> np.ndarray:
    """DS: ``-log(k(p) / n(p))`` with k = number of distinct rounded disparities in the window.

    Rounding is ``floor(d + 0.5)`` (integer disparity levels); ``n(p)`` is the
    number of valid pixels in the clipped window (centre included), so the
    value lies in [0, log n]: 0 when every valid pixel has its own level
    (scattered, least confident), ``log n`` when all share one.  Source:
    Poggi et al. ICCV 2017 (DS).
    """
    d = _as_disp(disp)
    r = _radius(radius)
    valid = np.isfinite(d)
    if not valid.any():
        return np.full(d.shape, np.nan, np.float32)
    lev = np.floor(np.where(valid, d, 0.0).astype(np.float64) + 0.5)
    lo, hi = lev[valid].min(), lev[valid].max()
    nbins = int(hi - lo) + 1
    if nbins > (1 << 22):
        raise InputError(f"disparity: range of rounded values [{lo:g}, {hi:g}] is implausibly large for DS "
                         f"(expected at most {1 << 22} integer levels)")
    labels = np.where(valid, lev - lo, -1).astype(np.int32)
    k, n = _k.distinct_counts(labels, r, nbins)
    with np.errstate(invalid="ignore", divide="ignore"):
        ds = -np.log(k / np.maximum(n, 1).astype(np.float64))
    return _finish(ds, valid)


def window_median(disp, radius: int = 5) -> np.ndarray:
    """Median of the valid disparities in each clipped window (float32 px; NaN at invalid centres).

    An even count gives the mean of the two middle values.
    """
    d = _as_disp(disp)
    return _k.window_nanmedian(d, _radius(radius)).astype(np.float32)


def median_deviation(disp, radius: int = 5) -> np.ndarray:
    """MDD: ``-|d_p - median_{q in N(p)} d_q|`` (px, <= 0; higher = more confident).

    Median over the valid pixels of the clipped window, centre included.
    Source: Spyropoulos et al. CVPR 2014 / Poggi et al. ICCV 2017 (MDD).
    """
    d = _as_disp(disp)
    med = _k.window_nanmedian(d, _radius(radius))
    return _finish(-np.abs(d.astype(np.float64) - med), np.isfinite(d))


def median_binary(disp, radius: int = 5, threshold: float = 3.0) -> np.ndarray:
    """MED: 1 where ``|d_p - median_window(d)| <= threshold`` px, else 0 (higher = more confident).

    Same median as :func:`median_deviation`.  Source: Poggi et al. ICCV 2017.
    """
    d = _as_disp(disp)
    t = nonneg(threshold, "threshold")
    med = _k.window_nanmedian(d, _radius(radius))
    with np.errstate(invalid="ignore"):
        ok = np.abs(d.astype(np.float64) - med) <= t
    return _finish(ok, np.isfinite(d))


def disparity_variance(disp, radius: int = 5) -> np.ndarray:
    """VAR: minus the (population) variance of the valid window disparities (px^2, <= 0).

    ``-(1/n) sum_q (d_q - mean_N(p))^2`` over the valid pixels of the clipped
    window, centre included.  Source: Haeusler et al. CVPR 2013 / Poggi et
    al. ICCV 2017 (VAR).
    """
    d = _as_disp(disp)
    valid, n, s1, s2, _ = _window_moments(d, _radius(radius))
    with np.errstate(invalid="ignore", divide="ignore"):
        m = s1 / n
        var = np.maximum(s2 / n - m * m, 0.0)
    return _finish(-var, valid)


def centre_deviation(disp, radius: int = 5) -> np.ndarray:
    """DVAR: minus the mean squared deviation of the window from the *centre* disparity (px^2, <= 0).

    ``-(1/n) sum_q (d_q - d_p)^2`` over the valid pixels q of the clipped
    window (centre included, it adds 0).  This equals ``-(VAR + (mean - d_p)^2)``:
    unlike VAR it also penalises a centre that sits away from its
    neighbourhood (an outlier inside a flat patch).  This is our choice for
    the "disparity variance" variant; it is not a verbatim port of any
    toolkit function.
    """
    d = _as_disp(disp)
    valid, n, s1, s2, shift = _window_moments(d, _radius(radius))
    c = np.where(valid, d.astype(np.float64) - shift, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        msd = np.maximum((s2 - 2.0 * c * s1 + n * c * c) / n, 0.0)
    return _finish(-msd, valid)


def disparity_range(disp, radius: int = 5) -> np.ndarray:
    """RNG: minus (max - min) of the valid window disparities (px, <= 0; higher = more confident).

    A cheap, robust-to-nothing cousin of VAR (extra measure, not in the toolkit).
    """
    d = _as_disp(disp)
    r = _radius(radius)
    valid = np.isfinite(d)
    k = np.ones((2 * r + 1, 2 * r + 1), np.uint8)
    hi = cv2.dilate(np.where(valid, d, -np.inf).astype(np.float32), k,
                    borderType=cv2.BORDER_CONSTANT, borderValue=-np.inf)
    lo = cv2.erode(np.where(valid, d, np.inf).astype(np.float32), k,
                   borderType=cv2.BORDER_CONSTANT, borderValue=np.inf)
    with np.errstate(invalid="ignore"):
        return _finish(-(hi.astype(np.float64) - lo), valid)


# --------------------------------------------------------------------------- gradients, discontinuities

def _axis_gradient(d: np.ndarray, axis: int) -> np.ndarray:
    """Central difference where both neighbours are valid, else one-sided, else 0 (float64)."""
    d = d.astype(np.float64)
    nxt = np.full_like(d, np.nan)
    prv = np.full_like(d, np.nan)
    if axis == 1:
        nxt[:, :-1] = d[:, 1:]
        prv[:, 1:] = d[:, :-1]
    else:
        nxt[:-1] = d[1:]
        prv[1:] = d[:-1]
    fn, fp = np.isfinite(nxt), np.isfinite(prv)
    with np.errstate(invalid="ignore"):
        g = np.where(fn & fp, 0.5 * (nxt - prv),
                     np.where(fn, nxt - d, np.where(fp, d - prv, 0.0)))
    return g


def gradient_magnitude(disp) -> np.ndarray:
    """DVM: minus the disparity gradient magnitude ``sqrt(g_x^2 + g_y^2)`` (px/px, <= 0).

    Per axis: central difference ``(d[+1] - d[-1]) / 2`` when both neighbours
    are valid, one-sided difference when only one is, 0 when neither (out of
    image or NaN).  Higher = smoother = more confident.
    """
    d = _as_disp(disp)
    gx, gy = _axis_gradient(d, 1), _axis_gradient(d, 0)
    return _finish(-np.hypot(gx, gy), np.isfinite(d))


def discontinuity_mask(disp, threshold: float = 1.0) -> np.ndarray:
    """Valid pixels whose disparity differs by more than ``threshold`` px from a valid 4-neighbour.

    Both sides of a jump are marked.  Invalid pixels are never
    discontinuities (a hole is not evidence of a depth edge).
    """
    d = _as_disp(disp).astype(np.float64)
    t = nonneg(threshold, "threshold")
    H, W = d.shape
    m = np.zeros((H, W), bool)
    with np.errstate(invalid="ignore"):
        jx = np.abs(d[:, 1:] - d[:, :-1]) > t  # NaN compares False
        jy = np.abs(d[1:] - d[:-1]) > t
    m[:, 1:] |= jx
    m[:, :-1] |= jx
    m[1:] |= jy
    m[:-1] |= jy
    return m


def distance_to_discontinuity(disp, threshold: float = 1.0, saturate: Optional[float] = None) -> np.ndarray:
    """DTD: Euclidean distance (px) to the nearest disparity discontinuity (larger = more confident).

    Discontinuities as in :func:`discontinuity_mask` (a jump of more than
    ``threshold`` px to a 4-neighbour, i.e. ``|grad d|`` above the
    threshold with one-sided differences).  Pixels on a discontinuity get
    0; without any discontinuity every pixel gets ``hypot(H, W)``.
    ``saturate`` caps the distance.  Source: Hu & Mordohai PAMI 2012 (DTD).
    """
    d = _as_disp(disp)
    dist = _distance_to(discontinuity_mask(d, threshold))
    return _finish(_saturate(dist, saturate), np.isfinite(d))


def distance_to_border(disp, saturate: Optional[float] = None) -> np.ndarray:
    """DB: ``min(x, y, W-1-x, H-1-y)`` px to the nearest image border (border pixels 0).

    ``saturate`` caps it.  Source: Spyropoulos et al. CVPR 2014 / Poggi et
    al. ICCV 2017 (DB).
    """
    d = _as_disp(disp)
    H, W = d.shape
    y = np.arange(H, dtype=np.float32)[:, None]
    x = np.arange(W, dtype=np.float32)[None, :]
    db = np.minimum(np.minimum(x, W - 1 - x), np.minimum(y, H - 1 - y))
    return _finish(_saturate(db, saturate), np.isfinite(d))


def distance_to_left_border(disp, saturate: Optional[float] = None) -> np.ndarray:
    """DLB: ``min(x, D)`` px to the left image border, saturated at ``D``.

    The left band ``x < D`` is where a pixel's match may fall outside the
    right image (occlusion by the border).  ``D = saturate``; ``None`` uses
    ``ceil(max valid disparity)`` (the registered method passes the frame's
    ``ndisp`` when known).  Source: Poggi et al. ICCV 2017 (DLB).
    """
    d = _as_disp(disp)
    valid = np.isfinite(d)
    H, W = d.shape
    if saturate is None:
        saturate = math.ceil(float(d[valid].max())) if valid.any() else W
    x = np.broadcast_to(np.arange(W, dtype=np.float32)[None, :], (H, W))
    return _finish(np.minimum(x, nonneg(saturate, "saturate")), valid)


# --------------------------------------------------------------------------- left / right

def left_right_consistency(disp, right_disp, interp: str = "nearest") -> np.ndarray:
    """LRC: ``-|d_L(x, y) - d_R(x - d_L(x, y), y)|`` (px, <= 0; higher = more consistent).

    ``interp="nearest"`` reads the right map at column ``floor(x - d_L + 0.5)``;
    ``"linear"`` interpolates linearly between the two neighbouring columns
    (both must be valid, except when the position is an exact column).  A
    match outside the right image or on an invalid right disparity gives NaN
    (lowest).  Source: Hu & Mordohai PAMI 2012 (LRC).
    """
    dl = _as_disp(disp)
    dr = _as_disp(right_disp, "right_disparity")
    if dr.shape != dl.shape:
        raise InputError(f"right_disparity: shape {dr.shape} differs from the left disparity shape {dl.shape}")
    if interp not in ("nearest", "linear"):
        raise ConfigError(f"lrc: interp must be 'nearest' or 'linear', got {interp!r}")
    H, W = dl.shape
    valid = np.isfinite(dl)
    xr = np.arange(W, dtype=np.float64)[None, :] - np.where(valid, dl, np.inf)  # invalid -> -inf
    rows = np.broadcast_to(np.arange(H)[:, None], (H, W))
    dl64 = dl.astype(np.float64)
    with np.errstate(invalid="ignore"):
        if interp == "nearest":
            j = np.floor(xr + 0.5)
            inside = valid & (j >= 0) & (j <= W - 1)
            ji = np.where(inside, j, 0).astype(np.intp)
            val = dr[rows, ji].astype(np.float64)
        else:
            x0 = np.floor(xr)
            w = xr - x0
            x1 = np.where(w > 0, x0 + 1, x0)
            inside = valid & (x0 >= 0) & (x1 <= W - 1)
            i0 = np.where(inside, x0, 0).astype(np.intp)
            i1 = np.where(inside, x1, 0).astype(np.intp)
            v0 = dr[rows, i0].astype(np.float64)
            v1 = dr[rows, i1].astype(np.float64)
            val = np.where(w > 0, (1 - w) * v0 + w * v1, v0)
        lrc = np.where(inside, -np.abs(dl64 - val), np.nan)
    return _finish(lrc, valid)


def uniqueness_disparity(disp) -> np.ndarray:
    """UCD: minus the number of *other* left pixels of the row mapping to the same right column.

    Each valid left pixel (x, y) maps to the integer column
    ``floor(x - d + 0.5)`` of the right image; ``UCD = -(c - 1)`` where ``c``
    counts the valid pixels of row y with the same target (0 = unique,
    more collisions = less confident).  Targets left of the image are
    counted like any other column (the collision is still a violation of
    uniqueness).  Source: Hu & Mordohai PAMI 2012 (uniqueness constraint,
    disparity-domain form).
    """
    d = _as_disp(disp)
    valid = np.isfinite(d)
    H, W = d.shape
    if not valid.any():
        return np.full((H, W), np.nan, np.float32)
    yy, xx = np.nonzero(valid)
    tgt = np.floor(xx - d[yy, xx].astype(np.float64) + 0.5).astype(np.int64)
    tmin = int(tgt.min())
    span = int(tgt.max()) - tmin + 1
    key = yy.astype(np.int64) * span + (tgt - tmin)
    if H * span <= 8 * H * W:  # the usual case: a dense table of (row, target) counts
        counts = np.bincount(key, minlength=H * span)[key]
    else:  # absurd disparities: count the occupied keys only
        _, inv, c = np.unique(key, return_inverse=True, return_counts=True)
        counts = c[inv.ravel()]
    out = np.full((H, W), np.nan, np.float32)
    out[yy, xx] = -(counts - 1)
    return out


# --------------------------------------------------------------------------- image-based

def distance_to_edges(disp, image, low: float = 50.0, high: float = 150.0,
                      saturate: Optional[float] = None) -> np.ndarray:
    """DTE: Euclidean distance (px) to the nearest Canny edge of the left image (larger = more confident).

    Edges: ``cv2.Canny`` (3x3 Sobel, L1 gradient) with hysteresis thresholds
    ``low``/``high`` (grey levels) on the grey left image (ITU-R 601 luma).
    Image edges often coincide with depth edges, where disparities fail;
    without any edge every pixel gets ``hypot(H, W)``.  Source: Haeusler et
    al. CVPR 2013 ("distance to edge"), as listed by Poggi et al. ICCV 2017.
    """
    d = _as_disp(disp)
    g = grey_image(image, shape=d.shape)
    lo, hi = nonneg(low, "low"), nonneg(high, "high")
    edges = cv2.Canny(g, lo, hi) > 0
    return _finish(_saturate(_distance_to(edges), saturate), np.isfinite(d))


def image_texture(disp, image, radius: int = 5) -> np.ndarray:
    """TEX: mean Sobel gradient magnitude of the grey left image over the clipped window (grey levels/px).

    ``|grad I| = sqrt(S_x^2 + S_y^2) / 8`` with the 3x3 Sobel kernels
    (replicated border), averaged over the in-image window pixels.  Textured
    regions match unambiguously: higher = more confident (extra measure).
    """
    d = _as_disp(disp)
    r = _radius(radius)
    g = grey_image(image, shape=d.shape).astype(np.float32)
    sx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
    sy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
    mag = np.hypot(sx.astype(np.float64), sy.astype(np.float64)) / 8.0
    tex = _box_sum(mag, r) / _box_sum(np.ones(d.shape), r)
    return _finish(tex, np.isfinite(d))


HANDCRAFTED_METHODS = ("da", "ds", "mdd", "med", "var", "dvar", "rng", "dvm", "dtd", "db", "dlb",
                       "lrc", "ucd", "dte", "tex")
