"""Per-frame curve results and their aggregation over a dataset (what the runner calls).

Typical use, one accumulator per (dataset, input, method)::

    proto = get_protocol("default")
    acc = CurveAccumulator(proto)
    for frame in sorted(frames, key=frame_id):          # order matters for ties="sort"
        sel = select_pixels(gt, masks, disp, conf, proto)
        row = frame_result(sel.err, sel.conf, proto, gt=sel.gt)   # per_frame.csv
        acc.add(sel.err, sel.conf, gt=sel.gt)
    summary = acc.result()

``err`` is always the per-pixel ABSOLUTE disparity error in px (1-D, the
evaluated pixels); the protocol turns it into the averaged value (px for
"epe", the indicator ``err > tau`` for "bad"). ``conf`` is float32, higher =
more confident, NaN already mapped to -inf (:func:`prepare_confidence`), or
None for the optimal curve only. ``gt`` (px at the same pixels) is only needed
for the D1 figures of protocols with ``d1_auc``.

Pooled aggregation is exact and memory-bounded: pixels are kept as float32
chunks up to ``memory_budget`` bytes and the rest is spilled to temporary
``.npy`` files; the curve is found with a two-pass radix selection of the
confidence thresholds at each prefix length (16 high bits, then 16 low bits of
an order-preserving uint32 key; compiled histogram passes) and one in-order
bucketing pass. The numbers
are bit-for-bit those of :func:`confbench.metrics.roc.roc_curve` on the
concatenated pixels (frames in the order added, pixels in frame order).
Frames with no evaluated pixel are skipped and counted (``n_skipped``).
"""
from __future__ import annotations

import os
import shutil
import tempfile
import weakref
from typing import Callable, Dict, Iterator, List, Optional, Tuple

import numpy as np
from numba import njit

from ..errors import InputError
from .disparity import d1_indicator
from .protocol import Protocol, get_protocol, prepare_confidence
from .roc import (_TieSums, _curve_from_sums, _finish, _takes, auc, auc_ratio, density_grid,
                  optimal_bad_auc_closed_form, optimal_curve, percentile_auc, percentile_curve,
                  prefix_lengths, roc_curve)

__all__ = ["frame_result", "CurveAccumulator", "metric_values", "DEFAULT_MEMORY_BUDGET"]

DEFAULT_MEMORY_BUDGET = 256 * 2 ** 20  # bytes of pixel chunks kept in memory


def metric_values(err, protocol: Protocol) -> np.ndarray:
    """float32 values averaged along the curves: ``err`` (px) or the bad-τ indicator."""
    e = np.asarray(err, dtype=np.float32).ravel()
    if protocol.metric == "epe":
        return e
    return (e > protocol.tau).astype(np.float32)


def _check_inputs(err, conf, gt) -> Tuple[np.ndarray, Optional[np.ndarray], Optional[np.ndarray]]:
    e = np.asarray(err, dtype=np.float32).ravel()
    if not np.isfinite(e).all() or (e < 0).any():
        raise InputError("err must hold finite absolute errors (px, >= 0)")
    c = None
    if conf is not None:
        c = np.asarray(conf).ravel()
        if c.size != e.size:
            raise InputError(f"err has {e.size} pixels but conf has {c.size}")
        c = prepare_confidence(c, None) + np.float32(0)   # NaN -> -inf; -0.0 -> +0.0
    g = None
    if gt is not None:
        g = np.asarray(gt, dtype=np.float32).ravel()
        if g.size != e.size:
            raise InputError(f"err has {e.size} pixels but gt has {g.size}")
    return e, c, g


def _empty_frame() -> Dict[str, object]:
    return {"n": 0, "skipped": True, "curve": None, "auc": None, "opt_curve": None,
            "opt_auc": None, "ratio": None, "mean": None}


def frame_result(err, conf, protocol, gt=None) -> Dict[str, object]:
    """Curves and AUCs of one frame.

    Returns ``n`` (pixels), ``mean`` (EPE px or bad rate over all of them),
    ``curve`` / ``opt_curve`` (float64, ``density_steps + 1`` points, metric
    units), ``auc`` / ``opt_auc`` (× ``protocol.scale``) and ``ratio``
    (auc / opt_auc); with ``conf=None`` the curve is the optimal one. With
    ``protocol.d1_auc`` and ``gt`` given, also ``d1_curve``, ``d1_auc`` and
    ``d1_opt_auc`` (closed form). No pixel: ``{"n": 0, "skipped": True, ...None}``.
    """
    p = get_protocol(protocol)
    e, c, g = _check_inputs(err, conf, gt)
    if e.size == 0:
        return _empty_frame()
    v = metric_values(e, p)
    dens = density_grid(p.density_steps)
    if p.thresholds == "percentile":
        opt = percentile_curve(v, -e, p.density_steps)      # AUC.py: -|d - gt| as confidence
        cur = opt if c is None else percentile_curve(v, c, p.density_steps)
        a, o = percentile_auc(cur) * p.scale, percentile_auc(opt) * p.scale
    else:
        opt = optimal_curve(v, dens, p.prefix)
        cur = opt if c is None else roc_curve(v, c, dens, p.ties, p.prefix)
        a, o = auc(cur, dens) * p.scale, auc(opt, dens) * p.scale
    out = {"n": int(e.size), "skipped": False, "mean": float(v.sum(dtype=np.float64) / v.size),
           "curve": cur, "auc": a, "opt_curve": opt, "opt_auc": o, "ratio": auc_ratio(a, o)}
    if p.d1_auc and g is not None:
        d1v = d1_indicator(e, g).astype(np.float32)
        d1c = (optimal_curve(d1v, dens, p.prefix) if c is None
               else roc_curve(d1v, c, dens, p.ties, p.prefix))
        eps = float(d1v.sum(dtype=np.float64) / d1v.size)
        out.update(d1=eps, d1_curve=d1c, d1_auc=auc(d1c, dens) * p.scale,
                   d1_opt_auc=optimal_bad_auc_closed_form(eps) * p.scale)
    return out


# ---------------------------------------------------------------------------
# streaming exact selection
# ---------------------------------------------------------------------------

def _f32_keys(c: np.ndarray) -> np.ndarray:
    """Order-preserving uint32 keys of float32 values (no NaN; -0.0 must be +0.0)."""
    b = c.view(np.uint32)
    return np.where(b >> np.uint32(31), ~b, b | np.uint32(0x80000000))


def _keys_to_f32(k: np.ndarray) -> np.ndarray:
    k = np.asarray(k, dtype=np.uint32)
    b = np.where(k >> np.uint32(31), k & np.uint32(0x7FFFFFFF), ~k)
    return b.astype(np.uint32).view(np.float32)


@njit(cache=True, nogil=True)
def _hist_hi(bits, hist):
    """Add the histogram of the high 16 bits of the order keys of float32 ``bits`` (uint32 view)."""
    for j in range(bits.shape[0]):
        b = bits[j]
        key = ~b if (b >> 31) else (b | np.uint32(0x80000000))
        hist[key >> 16] += 1


@njit(cache=True, nogil=True)
def _hist_lo(bits, lut, hist_lo):
    """Add, for keys whose high half maps to a slot in ``lut``, the histogram of their low 16 bits."""
    for j in range(bits.shape[0]):
        b = bits[j]
        key = ~b if (b >> 31) else (b | np.uint32(0x80000000))
        s = lut[key >> 16]
        if s >= 0:
            hist_lo[s, key & 0xFFFF] += 1


def _rank_in_hist(hist: np.ndarray, ranks: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """For ranks r >= 1 counted from the TOP bin: the bin holding each and #(items above it)."""
    from_top = np.cumsum(hist[::-1])
    j = np.searchsorted(from_top, ranks, side="left")
    b = hist.size - 1 - j
    above = from_top[j] - hist[b]
    return b, above


def _stream_prefix_sums(chunks: Callable[[], Iterator[Tuple[np.ndarray, np.ndarray]]],
                        n: int, ks: np.ndarray, ties: str) -> np.ndarray:
    """``prefix_sums`` over the concatenation of ``chunks()`` (each (conf f32 (m,), vals (C, m)))."""
    ks = np.asarray(ks, dtype=np.int64)
    nch = None
    pos_k = np.unique(ks[ks > 0])
    # pass 1: histogram of the high 16 bits of the keys
    hist_hi = np.zeros(65536, dtype=np.int64)
    for c, v in chunks():
        nch = v.shape[0]
        _hist_hi(np.ascontiguousarray(c).view(np.uint32), hist_hi)
    out = np.zeros((nch, ks.size), dtype=np.float64)
    if pos_k.size == 0:
        return out
    if int(hist_hi.sum()) != n:
        raise AssertionError("internal error: chunk sizes changed between passes")
    b_hi, above_hi = _rank_in_hist(hist_hi, pos_k)
    bins = np.unique(b_hi)
    lut = np.full(65536, -1, dtype=np.int64)
    lut[bins] = np.arange(bins.size)
    # pass 2: low 16 bits inside the bins that hold a threshold
    hist_lo = np.zeros((bins.size, 65536), dtype=np.int64)
    for c, _ in chunks():
        _hist_lo(np.ascontiguousarray(c).view(np.uint32), lut, hist_lo)
    keys = np.zeros(pos_k.size, dtype=np.uint32)
    c_gt = np.zeros(pos_k.size, dtype=np.int64)
    c_eq = np.zeros(pos_k.size, dtype=np.int64)
    for s, bin_ in enumerate(bins):
        sel = np.flatnonzero(b_hi == bin_)
        lo, above_lo = _rank_in_hist(hist_lo[s], pos_k[sel] - above_hi[sel])
        keys[sel] = (np.uint32(bin_) << np.uint32(16)) | lo.astype(np.uint32)
        c_gt[sel] = above_hi[sel] + above_lo
        c_eq[sel] = hist_lo[s][lo]
    thr = _keys_to_f32(keys).astype(np.float64)
    u = np.unique(thr)
    ti = np.searchsorted(u, thr)
    # pass 3: bucket sums in pixel order
    ts = _TieSums(u, nch, _takes(pos_k, ti, c_gt, u.size) if ties == "sort" else None)
    for c, v in chunks():
        ts.add(c, v)
    vals = _finish(pos_k, ti, c_gt, c_eq, ts, ties)
    out[:, ks > 0] = vals[:, np.searchsorted(pos_k, ks[ks > 0])]
    return out


class CurveAccumulator:
    """Aggregates one (dataset, input, method) over frames under a protocol.

    ``add(err, conf, gt=None)`` once per frame (``conf=None`` for the optimal
    curve only; do not mix), frames in sorted frame-id order; ``result()``
    any time. Per-image pooling: mean of the per-frame AUCs and curves.
    Pooled: the exact curve over all pixels (see the module docstring); in
    "sort" tie mode the order is frame order, then pixel order in a frame.
    ``memory_budget``: bytes of pixel data kept in memory before spilling to
    ``.npy`` files in a private temporary folder under ``tmpdir`` (removed by
    :meth:`close`, at exit, or when the accumulator is collected).
    """

    def __init__(self, protocol, memory_budget: int = DEFAULT_MEMORY_BUDGET, tmpdir=None):
        self.protocol = get_protocol(protocol)
        self.memory_budget = int(memory_budget)
        self._tmpdir_parent = tmpdir
        self._spill_dir: Optional[str] = None
        self._finalizer = None
        self._chunks: List[tuple] = []   # ("mem", conf, vals) or ("npy", conf_path, vals_path)
        self._mem_bytes = 0
        self._frames: List[Dict[str, object]] = []
        self._with_conf: Optional[bool] = None
        self._with_d1: Optional[bool] = None
        self.n_pixels = 0
        self.n_frames = 0
        self.n_skipped = 0
        self.n_spilled = 0
        self._d1_bad = 0.0
        self._sum_v = 0.0

    # -- feeding ---------------------------------------------------------
    def add(self, err, conf=None, gt=None) -> None:
        """Add one frame's evaluated pixels (1-D ``err`` px, ``conf`` or None, ``gt`` px for D1)."""
        e, c, g = _check_inputs(err, conf, gt)
        with_conf = c is not None
        if self._with_conf is None:
            self._with_conf = with_conf
        elif self._with_conf != with_conf:
            raise InputError("CurveAccumulator: every frame must come with a confidence, or none "
                             "(conf=None accumulates the optimal curve only)")
        want_d1 = self.protocol.d1_auc and g is not None
        if self.protocol.d1_auc:
            if self._with_d1 is None:
                self._with_d1 = want_d1
            elif self._with_d1 != want_d1:
                raise InputError("CurveAccumulator: pass gt for every frame or for none (D1 figures)")
        if e.size == 0:
            self.n_skipped += 1
            return
        self.n_frames += 1
        self.n_pixels += e.size
        if self.protocol.pooling == "per-image":
            r = frame_result(e, c, self.protocol, gt=g)
            self._frames.append({k: r[k] for k in r if k in
                                 ("curve", "auc", "opt_curve", "opt_auc", "d1_curve", "d1_auc",
                                  "d1_opt_auc", "mean", "n")})
            return
        v = metric_values(e, self.protocol)
        self._sum_v += float(v.sum(dtype=np.float64))
        rows = [v]
        if want_d1:
            d1v = d1_indicator(e, g).astype(np.float32)
            self._d1_bad += float(d1v.sum(dtype=np.float64))
            rows.append(d1v)
        vals = np.stack(rows)
        nbytes = vals.nbytes + (c.nbytes if c is not None else 0)
        if self._mem_bytes + nbytes <= self.memory_budget:
            self._chunks.append(("mem", c, vals))
            self._mem_bytes += nbytes
        else:
            self._chunks.append(self._spill(c, vals))

    def _spill(self, c, vals) -> tuple:
        if self._spill_dir is None:
            self._spill_dir = tempfile.mkdtemp(prefix="confbench-acc-", dir=self._tmpdir_parent)
            self._finalizer = weakref.finalize(self, shutil.rmtree, self._spill_dir, True)
        i = len(self._chunks)
        vp = os.path.join(self._spill_dir, f"{i:06d}_vals.npy")
        np.save(vp, vals)
        cp = None
        if c is not None:
            cp = os.path.join(self._spill_dir, f"{i:06d}_conf.npy")
            np.save(cp, c)
        self.n_spilled += 1
        return ("npy", cp, vp)

    def _iter(self, which: str) -> Iterator[Tuple[np.ndarray, np.ndarray]]:
        for kind, c, v in self._chunks:
            if kind == "npy":
                v = np.load(v)
                c = np.load(c) if c is not None else None
            if which == "method":
                yield c, v
            elif which == "optimal":
                yield -v[0], v[:1]          # ascending true error (negation is exact)
            else:  # "d1-optimal"
                yield -v[1], v[1:2]

    def close(self) -> None:
        """Drop the pixel data and remove spilled files."""
        self._chunks = []
        self._mem_bytes = 0
        if self._finalizer is not None:
            self._finalizer()
            self._finalizer = None
            self._spill_dir = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- results -----------------------------------------------------------
    def result(self) -> Dict[str, object]:
        """``curve``/``opt_curve`` (float64, steps+1 points, metric units), ``auc``/``opt_auc``
        (× scale), ``ratio``, ``mean``, ``n_pixels``, ``n_frames``, ``n_skipped``, ``pooling``;
        D1 keys when the protocol asks and gt was given. No frame: curves and AUCs are None."""
        p = self.protocol
        dens = density_grid(p.density_steps)
        base = {"pooling": p.pooling, "protocol": p.name, "densities": dens,
                "n_pixels": int(self.n_pixels), "n_frames": int(self.n_frames),
                "n_skipped": int(self.n_skipped)}
        if self.n_frames == 0:
            base.update(curve=None, auc=None, opt_curve=None, opt_auc=None, ratio=None, mean=None)
            return base
        if p.pooling == "per-image":
            fr = self._frames
            a = float(np.mean([f["auc"] for f in fr]))
            o = float(np.mean([f["opt_auc"] for f in fr]))
            base.update(curve=np.mean([f["curve"] for f in fr], axis=0), auc=a,
                        opt_curve=np.mean([f["opt_curve"] for f in fr], axis=0), opt_auc=o,
                        ratio=auc_ratio(a, o), mean=float(np.mean([f["mean"] for f in fr])),
                        mean_pooled=float(sum(f["mean"] * f["n"] for f in fr) / self.n_pixels))
            if "d1_auc" in fr[0]:
                base.update(d1_curve=np.mean([f["d1_curve"] for f in fr], axis=0),
                            d1_auc=float(np.mean([f["d1_auc"] for f in fr])),
                            d1_opt_auc=float(np.mean([f["d1_opt_auc"] for f in fr])))
            return base
        n = self.n_pixels
        lengths = prefix_lengths(n, dens, p.prefix)
        opt = _curve_from_sums(lambda ks: _stream_prefix_sums(lambda: self._iter("optimal"), n, ks, "exact"),
                               lengths, dens)[0]
        if self._with_conf:
            cur_all = _curve_from_sums(lambda ks: _stream_prefix_sums(lambda: self._iter("method"), n, ks, p.ties),
                                       lengths, dens)
        else:
            cur_all = None
        cur = opt if cur_all is None else cur_all[0]
        a, o = auc(cur, dens) * p.scale, auc(opt, dens) * p.scale
        base.update(curve=cur, auc=a, opt_curve=opt, opt_auc=o, ratio=auc_ratio(a, o),
                    mean=self._sum_v / n)
        if self._with_d1:
            if cur_all is not None:
                d1c = cur_all[1]
            else:
                d1c = _curve_from_sums(lambda ks: _stream_prefix_sums(lambda: self._iter("d1-optimal"), n, ks,
                                                                      "exact"), lengths, dens)[0]
            eps = self._d1_bad / n
            base.update(d1=eps, d1_curve=d1c, d1_auc=auc(d1c, dens) * p.scale,
                        d1_opt_auc=optimal_bad_auc_closed_form(eps) * p.scale)
        return base
