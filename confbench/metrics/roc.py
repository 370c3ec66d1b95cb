"""Density-error ROC curves, their AUC and the optimal (oracle) curve.

Pure functions on 1-D arrays of the evaluated pixels:

* ``err``: the per-pixel quantity averaged along the curve: the absolute
  disparity error in **px** for density-EPE curves, or a 0/1 indicator for
  density-bad-τ (and D1) curves;
* ``conf``: the confidence, **higher = more confident**; ``-inf`` is allowed
  (the caller maps NaN confidences to ``-inf``, "lowest"); NaN is refused.

A curve is sampled at densities ``δ`` (fractions of the pixels retained, most
confident first; :func:`density_grid`); its value at ``δ`` is the mean error of
the retained pixels. By SEDNet's convention the value at ``δ = 0`` is 0.

Prefix length (how many pixels density ``δ`` retains out of N):

* ``"trunc"``: ``floor(δ·N)`` (integer truncation, what SEDNet intends);
* ``"sednet"``: ``int(np.linspace(0, N, steps+1)[j])``, SEDNet's literal
  arithmetic on a uniform grid, which is one less than ``floor(j·N/steps)``
  for some N (e.g. N = 164) because of floating-point rounding;
* ``"exact"``: the fractional length ``δ·N``; the expected prefix sum is
  interpolated linearly inside the next pixel (or tie block).

When ``δ > 0`` retains no pixel (N < 1/δ) the value is the limit of the
prefix mean as the length goes to 0, i.e. the (expected) error of the most
confident pixel, so curves are never NaN.

Ties (pixels of equal confidence):

* ``"sort"``: the prefix of a STABLE descending sort by confidence (tied
  pixels kept in input order);
* ``"exact"``: the expected curve under uniformly random tie breaking: with
  threshold ``t`` the confidence of the k-th pixel, the expected prefix sum is
  ``sum(err[conf > t]) + (k - #(conf > t)) * mean(err[conf == t])``, linear
  inside each tie block;
* ``"numpy-argsort"``: the order of ``np.argsort(-conf)`` with numpy's
  default kind, on ``conf`` as given (pass float32, as SEDNet's tensors are):
  SEDNet's ``generate_statistic.py`` order bit for bit for the installed
  numpy (its unstable sort orders ties differently across numpy versions).

Cost: one ``np.sort`` of the confidence to find the thresholds, then one
compiled pass (numba) bucketing the pixels by at most ``2·len(densities)``
thresholds, O(N log N); sums are float64, accumulated in pixel order.
"""
from __future__ import annotations

from typing import Tuple

import numpy as np
from numba import njit

from ..errors import InputError
from .buckets import _NO_WEIGHTS, _bucket_w, _Buckets

#: NumPy >= 2.0's name of the trapezoidal rule; NumPy 1.x (>= 1.23 supported) calls the same
#: function np.trapz
_trapezoid = np.trapezoid if hasattr(np, "trapezoid") else np.trapz

__all__ = [
    "density_grid", "prefix_lengths", "prefix_sums", "roc_curve", "optimal_curve",
    "auc", "optimal_bad_auc_closed_form", "auc_ratio", "percentile_thresholds",
    "percentile_curve", "percentile_auc", "neg_percentile_curve", "curve_area", "ties_at_cuts",
    "finite_ranks_floor", "TIES", "PREFIXES",
]

TIES = ("exact", "sort", "numpy-argsort")
PREFIXES = ("trunc", "exact", "sednet")


def density_grid(steps: int = 20) -> np.ndarray:
    """Densities ``0, 1/steps, ..., 1`` (float64, length ``steps + 1``)."""
    steps = int(steps)
    if steps < 1:
        raise InputError(f"density steps must be >= 1, got {steps}")
    return np.arange(steps + 1, dtype=np.float64) / steps


def _is_uniform_grid(densities: np.ndarray) -> bool:
    n = densities.size - 1
    return n >= 1 and np.allclose(densities, np.arange(n + 1) / n, rtol=0, atol=1e-12)


def _check_densities(densities) -> np.ndarray:
    d = np.asarray(densities, dtype=np.float64).ravel()
    if d.size == 0 or not np.isfinite(d).all() or (d < 0).any() or (d > 1).any():
        raise InputError("densities must be a non-empty array of fractions in [0, 1]")
    return d


def prefix_lengths(n: int, densities, prefix: str = "trunc") -> np.ndarray:
    """How many pixels each density retains out of ``n`` (float64; integral unless ``"exact"``)."""
    d = _check_densities(densities)
    if prefix == "trunc":
        k = np.floor(d * n)
    elif prefix == "exact":
        k = d * n
    elif prefix == "sednet":
        if not _is_uniform_grid(d):
            raise InputError("prefix 'sednet' needs the uniform grid density_grid(steps)")
        k = np.linspace(0, n, d.size).astype(np.int64).astype(np.float64)
    else:
        raise InputError(f"unknown prefix rule '{prefix}' (expected one of {PREFIXES})")
    return np.clip(k, 0, n)


def _check_pair(err, conf) -> Tuple[np.ndarray, np.ndarray]:
    e = np.asarray(err)
    c = np.asarray(conf)
    if e.ndim == 1:
        e = e[None, :]
    if e.ndim != 2 or c.ndim != 1 or e.shape[1] != c.size:
        raise InputError(f"err and conf must be 1-D arrays of one length, got shapes "
                         f"{np.shape(err)} and {np.shape(conf)}")
    if c.size == 0:
        raise InputError("no pixels: a curve over an empty set is undefined")
    if np.isnan(c).any():
        raise InputError("confidence contains NaN; map it to -inf first "
                         "(confbench.metrics.protocol.prepare_confidence)")
    if not np.isfinite(e).all():
        raise InputError("errors must be finite")
    if c.dtype.kind != "f":
        c = c.astype(np.float64)
    return e, c


@njit(cache=True, nogil=True)
def _bucket_pass(conf, vals, u, cnt, sums, need_ptr, need_m, run_cnt, run_sum, nxt, partial):
    """One pass over pixels (in order) bucketing them by the sorted thresholds ``u``.

    Bucket ``2i + 1``: ``conf == u[i]``; ``2i``: ``u[i-1] < conf < u[i]``;
    ``2M``: above ``u[-1]``. Adds counts and float64 sums of each value
    channel per bucket into ``cnt`` / ``sums``. For the "sort" tie rule it also
    follows each tie block in pixel order: ``need_m[need_ptr[i]:need_ptr[i+1]]``
    (ascending) are the numbers of tied pixels wanted from block ``i``; when
    the running count reaches one, the running sums go to ``partial``. The
    running state (``run_cnt``, ``run_sum``, ``nxt``) persists across calls so
    chunks can be streamed in order.
    """
    n = conf.shape[0]
    m = u.shape[0]
    nch = vals.shape[0]
    track = need_m.shape[0] > 0
    for j in range(n):
        x = conf[j]
        lo = 0
        for i in range(m):                    # m <= 2*len(densities): a branch-free count
            lo += u[i] < x                    # beats a binary search here
        b = 2 * lo
        if lo < m:
            if u[lo] == x:
                b += 1
        cnt[b] += 1
        for ch in range(nch):
            sums[ch, b] += vals[ch, j]
        if track and (b & 1) == 1:
            run_cnt[lo] += 1
            for ch in range(nch):
                run_sum[ch, lo] += vals[ch, j]
            while nxt[lo] < need_ptr[lo + 1] and need_m[nxt[lo]] == run_cnt[lo]:
                for ch in range(nch):
                    partial[ch, nxt[lo]] = run_sum[ch, lo]
                nxt[lo] += 1


class _TieSums:
    """Per-threshold bucket totals, filled by one or more in-order :func:`_bucket_pass` calls."""

    def __init__(self, u: np.ndarray, nch: int, takes_per_thr=None):
        m = u.size
        self.u = u
        self.cnt = np.zeros(2 * m + 1, dtype=np.int64)
        self.sums = np.zeros((nch, 2 * m + 1), dtype=np.float64)
        if takes_per_thr is None:
            self.need_ptr = np.zeros(m + 1, dtype=np.int64)
            self.need_m = np.zeros(0, dtype=np.int64)
        else:
            lens = np.array([len(t) for t in takes_per_thr], dtype=np.int64)
            self.need_ptr = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
            self.need_m = (np.concatenate([np.asarray(t, dtype=np.int64) for t in takes_per_thr])
                           if lens.sum() else np.zeros(0, dtype=np.int64))
        self.run_cnt = np.zeros(m, dtype=np.int64)
        self.run_sum = np.zeros((nch, m), dtype=np.float64)
        self.nxt = self.need_ptr[:-1].copy()
        self.partial = np.zeros((nch, self.need_m.size), dtype=np.float64)

    def add(self, conf: np.ndarray, vals: np.ndarray) -> None:
        _bucket_pass(conf, np.ascontiguousarray(vals), self.u, self.cnt, self.sums, self.need_ptr,
                     self.need_m, self.run_cnt, self.run_sum, self.nxt, self.partial)

    def partial_sum(self, i: int, take: int) -> np.ndarray:
        """Sum of the first ``take`` tied pixels of block ``i`` (needs were registered)."""
        lo, hi = self.need_ptr[i], self.need_ptr[i + 1]
        j = lo + int(np.searchsorted(self.need_m[lo:hi], take))
        return self.partial[:, j]


def _takes(pos_k: np.ndarray, ti: np.ndarray, c_gt: np.ndarray, m: int):
    """For each threshold index, the sorted distinct numbers of tied pixels the prefixes need."""
    take = pos_k - c_gt
    return [np.unique(take[ti == i]) for i in range(m)]


def _finish(pos_k, ti, c_gt, c_eq, ts: "_TieSums", ties: str) -> np.ndarray:
    """Expected (exact) or stable-order (sort) prefix sums, shape (C, len(pos_k))."""
    cnt_above = np.append(np.cumsum(ts.cnt[::-1])[::-1], 0)
    sum_above = np.concatenate([np.cumsum(ts.sums[:, ::-1], axis=1)[:, ::-1],
                                np.zeros((ts.sums.shape[0], 1))], axis=1)
    if not (np.array_equal(cnt_above[2 * ti + 2], c_gt) and np.array_equal(ts.cnt[2 * ti + 1], c_eq)):
        raise AssertionError("internal error: threshold counts disagree between passes")
    s_gt = sum_above[:, 2 * ti + 2]
    s_eq = ts.sums[:, 2 * ti + 1]
    take = pos_k - c_gt                       # 1 <= take <= c_eq
    if ties == "exact":
        return s_gt + take * (s_eq / c_eq)
    out = s_gt.copy()
    for j in range(pos_k.size):
        out[:, j] += ts.partial_sum(int(ti[j]), int(take[j]))
    return out


def prefix_sums(err, conf, ks, ties: str = "exact") -> np.ndarray:
    """Sum of ``err`` over the first ``k`` pixels (descending confidence) for each integer ``k``.

    ``err`` may be (N,) or (C, N) (several value channels ordered by the same
    confidence); returns float64 of shape (C, len(ks)) (C = 1 for 1-D input).
    ``ties`` as in the module docstring ("exact": expected value). Sums are
    accumulated in float64 in pixel order.
    """
    e, c = _check_pair(err, conf)
    if ties not in TIES:
        raise InputError(f"unknown ties mode '{ties}' (expected one of {TIES})")
    n = c.size
    ks = np.asarray(ks, dtype=np.int64).ravel()
    if (ks < 0).any() or (ks > n).any():
        raise InputError(f"prefix lengths must lie in [0, {n}]")
    out = np.zeros((e.shape[0], ks.size), dtype=np.float64)
    pos_k = np.unique(ks[ks > 0])
    if pos_k.size == 0:
        return out
    if ties == "numpy-argsort":
        order = np.argsort(-c)                  # SEDNet: conf_est = -conf_est; conf_est.argsort()
        csum = np.cumsum(e[:, order], axis=1, dtype=np.float64)
        out[:, ks > 0] = csum[:, ks[ks > 0] - 1]
        return out
    s = np.sort(c)
    thr_k = s[n - pos_k]                       # the k-th largest confidence
    u = np.unique(thr_k).astype(np.float64)
    ti = np.searchsorted(u, thr_k.astype(np.float64))
    c_gt = n - np.searchsorted(s, thr_k, side="right")
    c_eq = np.searchsorted(s, thr_k, side="right") - np.searchsorted(s, thr_k, side="left")
    if ties == "sort":
        ts = _TieSums(u, e.shape[0], _takes(pos_k, ti, c_gt, u.size))
        ts.add(c, e)
    else:                                      # exact ties: order-free bucket sums (same order, same sums)
        ts = _Buckets(np.zeros(2 * u.size + 1, dtype=np.int64), np.zeros((e.shape[0], 2 * u.size + 1)))
        _bucket_w(np.ascontiguousarray(c), np.ascontiguousarray(e), _NO_WEIGHTS, u, ts.cnt, ts.sums)
    vals = _finish(pos_k, ti, c_gt, c_eq, ts, ties)
    out[:, ks > 0] = vals[:, np.searchsorted(pos_k, ks[ks > 0])]
    return out


def _curve_from_sums(sum_at, lengths: np.ndarray, densities: np.ndarray) -> np.ndarray:
    """Mean error at each (possibly fractional) prefix length; ``sum_at(ks)`` gives (C, len(ks))."""
    lo = np.floor(lengths).astype(np.int64)
    frac = lengths - lo
    hi = lo + (frac > 0)
    first = np.ones(1, dtype=np.int64)
    s = sum_at(np.concatenate([lo, hi, first]))
    L = lengths.size
    s_lo, s_hi, s_first = s[:, :L], s[:, L:2 * L], s[:, 2 * L:]
    total = s_lo + frac * (s_hi - s_lo)
    with np.errstate(invalid="ignore", divide="ignore"):
        curve = np.where(lengths > 0, total / np.where(lengths > 0, lengths, 1), s_first)
    curve[:, densities == 0] = 0.0
    return curve


def roc_curve(err, conf, densities=None, ties: str = "exact", prefix: str = "trunc") -> np.ndarray:
    """Mean ``err`` of the most confident ``δ`` share of the pixels, for each density ``δ``.

    ``densities`` defaults to :func:`density_grid` (20 steps). Returns float64
    of ``len(densities)`` (or (C, len) for (C, N) ``err``). See the module
    docstring for ``ties`` and ``prefix``.
    """
    d = density_grid() if densities is None else _check_densities(densities)
    e, c = _check_pair(err, conf)
    lengths = prefix_lengths(c.size, d, prefix)
    curve = _curve_from_sums(lambda ks: prefix_sums(e, c, ks, ties), lengths, d)
    return curve[0] if np.ndim(err) == 1 else curve


def optimal_curve(err, densities=None, prefix: str = "trunc") -> np.ndarray:
    """The oracle curve: pixels retained in ascending order of ``err`` (ties do not matter)."""
    e = np.asarray(err)
    key = -e if e.dtype.kind == "f" else -e.astype(np.float64)   # negation is exact
    return roc_curve(e, key, densities, ties="exact", prefix=prefix)


def auc(curve, densities=None) -> float:
    """Trapezoidal area under ``curve`` over ``densities`` (same units as the curve).

    On the uniform grid ``density_grid(steps)`` this is SEDNet's
    ``np.trapz(curve, dx=1/steps)``; otherwise the trapezoid over the given
    densities. Not scaled (protocols multiply by ``scale``).
    """
    y = np.asarray(curve, dtype=np.float64)
    d = density_grid(y.size - 1) if densities is None else _check_densities(densities)
    if d.size != y.size:
        raise InputError(f"curve has {y.size} points but {d.size} densities")
    if _is_uniform_grid(d):
        return float(_trapezoid(y, dx=1.0 / (d.size - 1)))
    return float(_trapezoid(y, x=d))


def optimal_bad_auc_closed_form(eps) -> float:
    """Area under the optimal density-bad curve for a bad rate ``eps`` (fraction, not ×100).

    With continuous density, the oracle keeps error 0 up to density 1 − ε and
    then (δ − 1 + ε)/δ, whose integral is ``ε + (1 − ε)·ln(1 − ε)`` (SEDNet's
    ``AUC_opt_D1``; 1 at ε = 1).
    """
    from scipy.special import xlogy

    e = float(eps)
    if not 0.0 <= e <= 1.0:
        raise InputError(f"bad rate must be a fraction in [0, 1], got {eps}")
    return float(e + xlogy(1.0 - e, 1.0 - e))


def auc_ratio(auc_value: float, opt_auc: float) -> float:
    """``auc / optimal auc`` (≥ 1 for sensible curves): 1.0 when both are 0, inf when only the optimum is 0."""
    a, o = float(auc_value), float(opt_auc)
    if o == 0.0:
        return 1.0 if a == 0.0 else float("inf")
    return a / o


# ---------------------------------------------------------------------------
# Percentile-threshold curve (mattpoggi/self-adapting-confidence, AUC.py)
# ---------------------------------------------------------------------------

def finite_ranks_floor(conf) -> np.ndarray:
    """``conf`` with -inf replaced by a finite value well below its smallest finite value
    (``min - max(1, |min|)``) and +inf by one well above the largest (``max + max(1, |max|)``),
    same dtype; 0 / 1 when nothing is finite.

    Percentile thresholds interpolate between neighbouring values, and ``inf - inf`` is NaN: with
    this substitution infinite confidences keep their rank (lowest / highest), every threshold is
    finite, a threshold interpolated between a substitute and a finite value lies strictly
    between them (so it keeps exactly the finite pixels on its side), and a threshold falling
    inside the block of substitutes takes the whole block.
    """
    c = np.asarray(conf)
    fin = np.isfinite(c)
    if fin.all():
        return c
    out = np.array(c, copy=True)
    t = c.dtype.type
    if fin.any():
        lo, hi = float(c[fin].min()), float(c[fin].max())
        with np.errstate(over="ignore"):
            s_lo, s_hi = t(lo - max(1.0, abs(lo))), t(hi + max(1.0, abs(hi)))
        if not np.isfinite(s_lo):
            s_lo = np.nextafter(t(lo), t(-np.inf))
        if not np.isfinite(s_hi):
            s_hi = np.nextafter(t(hi), t(np.inf))
        out[c == -np.inf] = s_lo
        out[c == np.inf] = s_hi
    else:
        out[c == -np.inf] = t(0)
        out[c == np.inf] = t(1)
    return out


def percentile_thresholds(conf, steps: int = 20) -> np.ndarray:
    """``np.percentile(conf, q)`` for ``q = 100/steps · t``, t = 1..steps-1 (ascending q).

    Infinite values are ranked through :func:`finite_ranks_floor` first (no NaN threshold)."""
    c = finite_ranks_floor(np.asarray(conf))
    qs = [100.0 / steps * t for t in range(1, steps)]
    return np.asarray([np.percentile(c, q) for q in qs])


def _subset_means(e: np.ndarray, c: np.ndarray, thr: np.ndarray, keep_ge: bool):
    """(sums, counts) of ``e`` over ``c >= t`` (keep_ge) or ``c <= t`` for each threshold ``t``."""
    cc = c if thr.dtype == c.dtype else c.astype(np.result_type(c, thr))
    u = np.unique(thr)
    if keep_ge:
        # bucket b holds u[b-1] <= conf < u[b]
        b = np.searchsorted(u, cc, side="right")
        cnt = np.bincount(b, minlength=u.size + 1)
        sm = np.bincount(b, weights=e, minlength=u.size + 1)
        cnt_sel = np.cumsum(cnt[::-1])[::-1][1:]              # pixels with conf >= u[i]
        sum_sel = np.cumsum(sm[::-1])[::-1][1:]
    else:
        # bucket b holds u[b-1] < conf <= u[b]
        b = np.searchsorted(u, cc, side="left")
        cnt = np.bincount(b, minlength=u.size + 1)
        sm = np.bincount(b, weights=e, minlength=u.size + 1)
        cnt_sel = np.cumsum(cnt)[:u.size]                    # pixels with conf <= u[i]
        sum_sel = np.cumsum(sm)[:u.size]
    idx = np.searchsorted(u, thr)
    return sum_sel[idx], cnt_sel[idx]


def percentile_curve(err, conf, steps: int = 20) -> np.ndarray:
    """AUC.py's curve, returned in ascending nominal density ``0, 1/steps, ..., 1``.

    Subset ``t`` keeps the pixels with ``conf >= percentile(conf, 100·t/steps)``
    (tied pixels enter together, so its real density may exceed the nominal
    ``1 − t/steps``); the value is the mean ``err`` of the subset. The point at
    density 1 is the mean over all pixels and the point at 0 is 0. Use
    :func:`percentile_auc` for AUC.py's area (its point order, dx = 1/steps).
    """
    e, c = _check_pair(err, conf)
    if e.shape[0] != 1:
        raise InputError("percentile_curve takes one error channel")
    e = e[0].astype(np.float64)
    c = finite_ranks_floor(c)
    thr = percentile_thresholds(c, steps)                 # ascending in q
    sm, cnt = _subset_means(e, c, thr, keep_ge=True)
    pts = sm / cnt                                        # cnt >= 1: the maximum is >= any percentile
    ref = np.concatenate([[e.sum() / e.size], pts, [0.0]])  # AUC.py order: density 1 -> 0
    return ref[::-1].copy()


def neg_percentile_curve(err, conf, steps: int = 20) -> np.ndarray:
    """LAF-Net ``evaluate.py``'s curve, in ascending nominal density ``0, 1/steps, ..., 1``.

    With ``n = -conf``, point ``t`` (t = 1..steps) is the mean ``err`` over ``n <= np.percentile(n,
    100·t/steps)`` (ties enter together; t = steps is every pixel). The script has no density-0
    point; the value stored there is 0 and is not part of its area (``density_zero = "omit"``,
    :func:`curve_area`). Infinite values are ranked through :func:`finite_ranks_floor`.
    """
    e, c = _check_pair(err, conf)
    if e.shape[0] != 1:
        raise InputError("neg_percentile_curve takes one error channel")
    e = e[0].astype(np.float64)
    n = finite_ranks_floor(-c)
    qs = [100.0 / steps * t for t in range(1, steps + 1)]
    thr = np.asarray([np.percentile(n, q) for q in qs])
    sm, cnt = _subset_means(e, n, thr, keep_ge=False)
    return np.concatenate([[0.0], sm / cnt])             # cnt >= 1: the minimum is <= any percentile


def curve_area(curve, steps: int, thresholds: str = "prefix", density_zero: str = "keep") -> float:
    """Area of a ``steps + 1``-point curve on the uniform grid, unscaled.

    ``density_zero = "keep"``: trapezoid over densities 0 ... 1 (AUC.py's own point order for
    ``thresholds = "percentile"``); ``"omit"``: trapezoid with dx = 1/steps over the points at
    1/steps ... 1 only (LAF-Net's ``np.trapz(ROC, dx=1/intervals)`` on its 20 points).
    """
    y = np.asarray(curve, dtype=np.float64)
    if y.size != int(steps) + 1:
        raise InputError(f"curve has {y.size} points, expected {int(steps) + 1}")
    if density_zero == "omit":
        return float(_trapezoid(y[1:], dx=1.0 / steps))
    if thresholds == "percentile":
        return percentile_auc(y, steps)
    return auc(y, density_grid(steps))


def ties_at_cuts(conf, ks) -> int:
    """How many prefix lengths ``k`` in ``ks`` cut through a block of tied confidences (so that a
    sort-order protocol's number depends on how the ties are ordered). 0 for ``k = 0``."""
    c = np.asarray(conf).ravel()
    ks = np.asarray(ks, dtype=np.int64).ravel()
    ks = ks[(ks > 0) & (ks <= c.size)]
    if ks.size == 0:
        return 0
    s = np.sort(c)
    thr = s[c.size - ks]
    above = c.size - np.searchsorted(s, thr, side="right")
    eq = np.searchsorted(s, thr, side="right") - np.searchsorted(s, thr, side="left")
    return int(np.sum((ks - above) < eq))


def percentile_auc(curve, steps: int = None) -> float:
    """AUC.py's area: ``np.trapz`` over the points in its order (density 1 → 0) with dx = 1/steps."""
    y = np.asarray(curve, dtype=np.float64)
    steps = y.size - 1 if steps is None else int(steps)
    if y.size != steps + 1:
        raise InputError(f"percentile curve has {y.size} points, expected {steps + 1}")
    return float(_trapezoid(y[::-1], dx=1.0 / steps))
