"""Uncertainty of the reported AUCs: bootstrap over frames, paired comparisons, Wilcoxon.

Frames are the sampling unit (pixels of one frame are not independent). A bootstrap replicate
draws ``n`` frames with replacement (:func:`frame_counts`: how often each frame is drawn; seeded
with :class:`numpy.random.default_rng`, so results are deterministic for a given seed):

* per-image protocols: the statistic is the mean of the per-frame AUCs of the drawn frames;
* pooled protocols: the pooled curve is recomputed over the drawn frames' pixels (a frame drawn
  twice contributes its pixels twice), its AUC is the replicate. With ``ties = "exact"`` and
  prefix thresholds this uses one sort of all pixels and weighted prefix sums per replicate
  (:func:`pooled_auc_weighted`, equal to rebuilding the curve); other tie rules rebuild it with
  :class:`~confbench.metrics.pooling.CurveAccumulator` (drawn frames in frame order, copies of a
  frame adjacent), which re-sorts every pixel per replicate: those use the first
  :data:`SLOW_MAX_BOOT` draws only (``n_boot`` of the result says how many).

Intervals are percentile intervals of the replicates (``level`` = 0.95 -> 2.5 % and 97.5 %
quantiles); ``se`` is their standard deviation. Paired comparisons use the SAME draws for both
methods; the two-sided bootstrap p value is ``min(1, 2 min(P(d <= 0), P(d >= 0)))`` over the
replicates ``d`` of the difference. :func:`wilcoxon_p` is SciPy's signed-rank test on per-frame
AUC differences (``nan`` with fewer than 1 non-zero difference).
"""
from __future__ import annotations

from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..errors import InputError
from .criteria import criteria
from .protocol import Protocol, get_protocol

__all__ = ["frame_counts", "bootstrap_mean", "pooled_auc_weighted", "bootstrap_pooled", "paired_bootstrap",
           "wilcoxon_p", "interval", "DEFAULT_BOOT", "DEFAULT_SEED"]

DEFAULT_BOOT = 1000
DEFAULT_SEED = 0
#: resamples for pooled protocols whose tie rule needs a full re-sort per replicate
SLOW_MAX_BOOT = 100


def frame_counts(n_frames: int, n_boot: int = DEFAULT_BOOT, seed: int = DEFAULT_SEED) -> np.ndarray:
    """(n_boot, n_frames) int array: how often each frame is drawn in each replicate."""
    if n_frames < 1:
        raise InputError("bootstrap needs at least one frame")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n_frames, size=(int(n_boot), n_frames))
    out = np.zeros((int(n_boot), n_frames), dtype=np.int64)
    np.add.at(out, (np.repeat(np.arange(int(n_boot)), n_frames), idx.ravel()), 1)
    return out


def interval(est: float, reps: np.ndarray, level: float = 0.95) -> Dict[str, float]:
    """``{"est", "se", "lo", "hi", "n_boot"}`` from replicates (percentile interval)."""
    reps = np.asarray(reps, dtype=np.float64)
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(reps, [a, 1.0 - a]) if reps.size else (np.nan, np.nan)
    se = float(np.std(reps, ddof=1)) if reps.size > 1 else float("nan")
    return {"est": float(est), "se": se, "lo": float(lo), "hi": float(hi), "n_boot": int(reps.size)}


def bootstrap_mean(values: Sequence[float], n_boot: int = DEFAULT_BOOT, seed: int = DEFAULT_SEED,
                   level: float = 0.95, counts: Optional[np.ndarray] = None) -> Dict[str, float]:
    """Bootstrap interval of the mean of per-frame values (per-image protocols)."""
    x = np.asarray(values, dtype=np.float64)
    w = frame_counts(x.size, n_boot, seed) if counts is None else counts
    reps = (w @ x) / x.size
    return interval(float(x.mean()), reps, level)


# ---------------------------------------------------------------------------
# pooled
# ---------------------------------------------------------------------------

class _Sorted:
    """All pixels of (dataset, input, method) sorted once by descending confidence, kept per frame
    as (block index, running sum) so that a replicate's pooled curve costs O(F log N) per density
    point instead of a pass over every pixel: the k-th pixel of the weighted order is found by a
    binary search over the tie blocks (count below a block = sum over frames of weight x that
    frame's pixels in earlier blocks), exact ties interpolate linearly inside the block."""

    def __init__(self, frames: List[tuple], protocol: Protocol):
        """``frames``: per frame ``(err, conf or None, gt or None)`` or ``(err, None, gt, table)``
        (a stored tie table, :class:`confbench.results.store.Table`)."""
        from .pooling import _check_inputs, criterion_values

        p = protocol
        vs, cs, ns, fs = [], [], [], []
        for i, fr in enumerate(frames):
            table = fr[3] if len(fr) > 3 else None
            if table is not None:         # a stored tie table: one weighted item per distinct value
                vs.append(table.sums[0].astype(np.float64))
                cs.append(table.values.astype(np.float64))
                ns.append(table.counts.astype(np.float64))
                fs.append(np.full(table.values.size, i, dtype=np.int64))
                continue
            e, c, g = _check_inputs(*fr[:3])
            v = criterion_values(e, criteria(p)[0], g).astype(np.float64)
            vs.append(v)
            cs.append(-v if c is None else c.astype(np.float64))   # optimal: ascending error
            ns.append(np.ones(v.size))
            fs.append(np.full(v.size, i, dtype=np.int64))
        v, c, w, f = np.concatenate(vs), np.concatenate(cs), np.concatenate(ns), np.concatenate(fs)
        order = np.argsort(-c, kind="stable")
        v, w, f, cs_sorted = v[order], w[order], f[order], c[order]
        new_block = np.ones(cs_sorted.size, dtype=bool)
        new_block[1:] = cs_sorted[1:] != cs_sorted[:-1]
        blk = np.cumsum(new_block) - 1
        self.n_blocks = int(blk[-1]) + 1
        self.blocks, self.csums, self.ccounts, self.sizes = [], [], [], []
        by_frame = np.argsort(f, kind="stable")          # per frame, still in block order
        bounds = np.concatenate([[0], np.cumsum(np.bincount(f, minlength=len(frames)))])
        for i in range(len(frames)):
            sel = by_frame[bounds[i]:bounds[i + 1]]
            self.blocks.append(blk[sel])
            self.csums.append(np.concatenate([[0.0], np.cumsum(v[sel])]))
            self.ccounts.append(np.concatenate([[0.0], np.cumsum(w[sel])]))
            self.sizes.append(float(w[sel].sum()))
        self.sizes = np.asarray(self.sizes, dtype=np.float64)
        self.protocol = p

    def _at(self, W: np.ndarray, b: np.ndarray):
        """Weighted (count, sum) of the pixels in blocks <= b (b: (B, K) ints, -1 = none)."""
        cn = np.zeros(b.shape)
        sm = np.zeros(b.shape)
        for i, (bf, cf, nf) in enumerate(zip(self.blocks, self.csums, self.ccounts)):
            idx = np.searchsorted(bf, b, side="right")
            w = W[:, i][:, None]
            cn += w * nf[idx]
            sm += w * cf[idx]
        return cn, sm

    def aucs(self, W: np.ndarray) -> np.ndarray:
        """Pooled AUC for each row of frame weights ``W`` (B, F)."""
        from .roc import curve_area, density_grid

        p = self.protocol
        W = np.atleast_2d(np.asarray(W, dtype=np.float64))
        dens = density_grid(p.density_steps)
        N = W @ self.sizes                                             # (B,)
        if p.prefix == "trunc":
            L = np.floor(dens[None, :] * N[:, None])
        elif p.prefix == "exact":
            L = dens[None, :] * N[:, None]
        else:                                                          # SEDNet's int(linspace)
            L = np.linspace(0, N, dens.size, axis=1).astype(np.int64).astype(np.float64)
        L = np.clip(L, 0, N[:, None])
        k = np.where((L > 0) & (L < 1), 1.0, L)                        # limit value below one pixel
        lo = np.zeros(k.shape, dtype=np.int64)
        hi = np.full(k.shape, self.n_blocks - 1, dtype=np.int64)
        while np.any(lo < hi):                                         # first block with count >= k
            mid = (lo + hi) // 2
            cn, _ = self._at(W, mid)
            ok = cn >= k
            hi = np.where(ok, mid, hi)
            lo = np.where(ok, lo, mid + 1)
        cn_hi, s_hi = self._at(W, lo)
        cn_lo, s_lo = self._at(W, lo - 1)
        width = cn_hi - cn_lo
        s = s_lo + (k - cn_lo) * np.where(width > 0, (s_hi - s_lo) / np.where(width > 0, width, 1), 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            curve = np.where(k > 0, s / np.where(k > 0, k, 1), 0.0)
        curve[:, dens == 0] = 0.0
        out = np.array([curve_area(cv, p.density_steps, p.thresholds, p.density_zero) for cv in curve]) * p.scale
        out[N == 0] = np.nan
        return out

    def auc(self, w: np.ndarray) -> float:
        return float(self.aucs(np.asarray(w)[None, :])[0])


def _fast_ok(p: Protocol) -> bool:
    return p.pooling == "pooled" and p.thresholds == "prefix" and p.ties == "exact"


def pooled_auc_weighted(frames, protocol, weights) -> float:
    """Pooled AUC (primary criterion) with frame ``weights`` (copies per frame), exact ties only."""
    p = get_protocol(protocol)
    if not _fast_ok(p):
        raise InputError("pooled_auc_weighted needs a pooled prefix protocol with ties='exact'")
    return _Sorted(frames, p).auc(np.asarray(weights))


def _slow_auc(frames, p: Protocol, w: np.ndarray) -> float:
    """Pooled AUC of the drawn frames (copies adjacent, frames in order) under any tie rule."""
    from .pooling import _check_inputs, criterion_values
    from .roc import curve_area, density_grid, optimal_curve, roc_curve

    vs, cs = [], []
    for i, k in enumerate(w):
        if k == 0:
            continue
        e, c, g = _check_inputs(*frames[i][:3])
        v = criterion_values(e, criteria(p)[0], g)
        vs += [v] * int(k)
        cs += [c] * int(k)
    if not vs:
        return float("nan")
    v = np.concatenate(vs)
    dens = density_grid(p.density_steps)
    cur = optimal_curve(v, dens, p.prefix) if cs[0] is None else roc_curve(v, np.concatenate(cs), dens, p.ties, p.prefix)
    return curve_area(cur, p.density_steps, p.thresholds, p.density_zero) * p.scale


def _per_distinct_draw(stat: Callable[[np.ndarray], np.ndarray], counts: np.ndarray) -> np.ndarray:
    """``stat(counts)`` (one value per row of frame weights) computed once per distinct row: F
    frames have C(2F-1, F) distinct draws (35 for 4 frames, 462 for 6), so most of a small run's
    1000 replicates repeat an earlier draw; each row's value depends on that row alone, so the result is the same
    bits as computing every row."""
    uniq, inv = np.unique(counts, axis=0, return_inverse=True)
    if len(uniq) == len(counts):
        return stat(counts)
    return np.asarray(stat(uniq))[inv.reshape(-1)]


def _pooled_reps(frames, p: Protocol, counts: np.ndarray) -> Tuple[float, np.ndarray]:
    ones = np.ones(len(frames), dtype=np.int64)
    optimum = all(f[1] is None and (len(f) < 4 or f[3] is None) for f in frames)
    if p.optimum == "closed-form" and optimum:
        from .pooling import _check_inputs, criterion_values
        from .roc import optimal_bad_auc_closed_form

        sums, ns = [], []
        for fr in frames:
            e, _, g = _check_inputs(*fr[:3])
            v = criterion_values(e, criteria(p)[0], g)
            sums.append(float(v.sum(dtype=np.float64)))
            ns.append(v.size)
        sums, ns = np.array(sums), np.array(ns, dtype=np.float64)
        cf = lambda w: optimal_bad_auc_closed_form(float(w @ sums / (w @ ns))) * p.scale  # noqa: E731
        return cf(ones), _per_distinct_draw(lambda c: np.array([cf(w) for w in c]), counts)
    if _fast_ok(p) or optimum:   # the optimum does not depend on ties
        s = _Sorted(frames, p)
        reps = _per_distinct_draw(lambda c: np.concatenate([s.aucs(c[i:i + 250]) for i in range(0, len(c), 250)]),
                                  counts)
        return s.auc(ones), reps
    return _slow_auc(frames, p, ones), _per_distinct_draw(lambda c: np.array([_slow_auc(frames, p, w) for w in c]),
                                                          counts[:SLOW_MAX_BOOT])


def bootstrap_pooled(frames, protocol, n_boot: int = DEFAULT_BOOT, seed: int = DEFAULT_SEED,
                     level: float = 0.95, counts: Optional[np.ndarray] = None) -> Dict[str, float]:
    """Bootstrap interval of a pooled AUC: ``frames`` = [(err, conf or None, gt or None), ...] in
    frame order; each replicate recomputes the pooled curve over the drawn frames."""
    p = get_protocol(protocol)
    if not frames:
        raise InputError("bootstrap needs at least one frame")
    w = frame_counts(len(frames), n_boot, seed) if counts is None else counts
    est, reps = _pooled_reps(frames, p, w)
    return interval(est, reps, level)


def paired_bootstrap(a, b, protocol=None, n_boot: int = DEFAULT_BOOT, seed: int = DEFAULT_SEED,
                     level: float = 0.95) -> Dict[str, float]:
    """Interval and two-sided p of ``stat(A) - stat(B)`` on the same frames with the same draws.

    ``a``/``b``: per-frame AUC sequences (per-image: the statistic is their mean) or, with a
    pooled ``protocol``, lists of per-frame (err, conf, gt) on the same frames."""
    p = get_protocol(protocol) if protocol is not None else None
    n = len(a)
    if n != len(b) or n == 0:
        raise InputError(f"paired comparison needs the same frames for both (got {len(a)} and {len(b)})")
    w = frame_counts(n, n_boot, seed)
    if p is None or p.pooling == "per-image":
        xa, xb = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        d = xa - xb
        est, reps = float(d.mean()), (w @ d) / n
    else:
        ea, ra = _pooled_reps(a, p, w)
        eb, rb = _pooled_reps(b, p, w)
        est, reps = ea - eb, ra - rb      # same draws (the slow path keeps the first ones for both)
    out = interval(est, reps, level)
    out["p"] = float(min(1.0, 2 * min(np.mean(reps <= 0), np.mean(reps >= 0))))
    return out


def wilcoxon_p(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided Wilcoxon signed-rank p value of per-frame differences (SciPy; exact for small n)."""
    from scipy.stats import wilcoxon

    d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    d = d[np.isfinite(d)]
    if d.size == 0 or np.all(d == 0):
        return float("nan")
    return float(wilcoxon(d).pvalue)
