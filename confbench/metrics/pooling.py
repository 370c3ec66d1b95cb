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
evaluated pixels; float32, or float64 kept as float64: sums are float64
either way); each criterion of the protocol turns it into the averaged value
(px for "epe", the indicator ``err > tau`` for "bad", the D1 indicator for
"d1"). ``conf`` is higher = more confident; it goes through
:func:`~confbench.metrics.protocol.prepare_confidence` (float32, every
non-finite value -> -inf, the lowest), or is None for the optimal curve only.
``gt`` (px at the same pixels) is needed for D1 criteria and the D1 figures
of protocols with ``d1_auc``.

Result keys (every scalar becomes a per_frame.csv / summary.csv column, every
``*curve`` key a curve): ``n``, ``mean``, ``auc``, ``opt_auc``, ``ratio``,
``curve``, ``opt_curve`` for the primary criterion; ``auc_<c>``,
``opt_auc_<c>``, ``ratio_<c>``, ``mean_<c>``, ``<c>_curve``,
``<c>_opt_curve`` per extra criterion ``<c>`` (e.g. ``auc_bad3``); with
``baselines``: ``opt_auc_sorted``, ``opt_auc_closed`` (bad-τ / D1),
``random_auc`` (suffixed likewise); ``ties_at_cuts`` (prefix thresholds:
how many density cuts fall inside a block of tied confidences, i.e. where a
sort-order protocol's number depends on the tie order); the D1 keys of
``d1_auc``; the uncertainty statistics of ``uncertainty_stats``.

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
from typing import Dict, Iterator, List, Optional, Tuple

import numpy as np

from ..errors import InputError
from .disparity import d1_indicator
from .criteria import Criterion, criteria, criterion_values
from .protocol import Protocol, get_protocol, prepare_confidence
from .pooled import _criterion_columns, _d1_columns, pooled_result
from .reduction import Reduction
from .roc import (auc_ratio, density_grid,
                  neg_percentile_curve, optimal_curve, percentile_curve,
                  prefix_lengths, roc_curve, ties_at_cuts)

__all__ = ["frame_result", "CurveAccumulator", "metric_values", "criterion_values",
           "DEFAULT_MEMORY_BUDGET"]

DEFAULT_MEMORY_BUDGET = 256 * 2 ** 20  # bytes of pixel chunks kept in memory


def metric_values(err, protocol: Protocol, gt=None) -> np.ndarray:
    """Values of the protocol's PRIMARY criterion (see :func:`criterion_values`)."""
    return criterion_values(err, criteria(get_protocol(protocol))[0], gt)


def _check_inputs(err, conf, gt) -> Tuple[np.ndarray, Optional[np.ndarray], Optional[np.ndarray]]:
    e = np.asarray(err).ravel()
    if e.dtype != np.float64:
        e = e.astype(np.float32, copy=False)     # float64 errors keep their precision
    if not np.isfinite(e).all() or (e < 0).any():
        raise InputError("err must hold finite absolute errors (px, >= 0)")
    c = None
    if conf is not None:
        c = np.asarray(conf).ravel()
        if c.size != e.size:
            raise InputError(f"err has {e.size} pixels but conf has {c.size}")
        c = prepare_confidence(c)
    g = None
    if gt is not None:
        g = np.asarray(gt, dtype=np.float32).ravel()
        if g.size != e.size:
            raise InputError(f"err has {e.size} pixels but gt has {g.size}")
    return e, c, g


def _empty_frame() -> Dict[str, object]:
    return {"n": 0, "skipped": True, "curve": None, "auc": None, "opt_curve": None,
            "opt_auc": None, "ratio": None, "mean": None}


def _needs_gt(p: Protocol) -> bool:
    return any(k.kind == "d1" for k in criteria(p))


def _uncertainty_stats(e: np.ndarray, c: Optional[np.ndarray], k: float,
                       sums: Optional[Dict[str, float]] = None) -> Dict[str, float]:
    """SEDNet's statistics (``generate_statistic.py``) with S = -conf, in float64."""
    x = np.asarray(e, dtype=np.float64)
    mu, sd = float(x.mean()), float(x.std())
    out = {"inlier_share_soft": float(np.mean(np.abs(x - mu) < k * sd)),
           "inlier_share_hard": float(np.mean(x < k))}
    if c is not None:
        fin = np.isfinite(c)
        S = -np.asarray(c[fin], dtype=np.float64)
        xf = x[fin]
        if S.size:
            ds, dx = S - S.mean(), xf - xf.mean()
            den = np.sqrt(np.sum(ds * ds) * np.sum(dx * dx))
            out["pearson"] = float(np.sum(ds * dx) / den) if den > 0 else float("nan")
            m = np.abs(xf - S)
            out["abs_epe_minus_s_mean"] = float(m.mean())
            out["abs_epe_minus_s_std"] = float(m.std())
        out["n_nonfinite_conf"] = int((~fin).sum())
    return out


def _frame_curves(p: Protocol, crits: List[Criterion], V: np.ndarray, e: np.ndarray,
                  c: Optional[np.ndarray]):
    """(method curves (C, S+1) or None, optimal curves (C, S+1)) of one frame."""
    steps = p.density_steps
    dens = density_grid(steps)
    opt, cur = [], []
    for i, k in enumerate(crits):
        if p.thresholds == "prefix":
            opt.append(optimal_curve(V[i], dens, p.prefix))
        else:
            fn = percentile_curve if p.thresholds == "percentile" else neg_percentile_curve
            okey = -V[i] if k.kind == "d1" else -e          # AUC.py / LAF: -|d - gt| as the confidence
            opt.append(fn(V[i], okey, steps))
            if c is not None:
                cur.append(fn(V[i], c, steps))
    if c is None:
        return None, np.stack(opt)
    if p.thresholds == "prefix":
        return np.atleast_2d(roc_curve(V, c, dens, p.ties, p.prefix)), np.stack(opt)
    return np.stack(cur), np.stack(opt)


def frame_result(err, conf, protocol, gt=None) -> Dict[str, object]:
    """Curves and AUCs of one frame (keys: see the module docstring).

    ``n`` (pixels), ``mean`` (EPE px or bad rate over all of them), ``curve`` / ``opt_curve``
    (float64, ``density_steps + 1`` points, metric units), ``auc`` / ``opt_auc`` (× ``scale``),
    ``ratio`` (auc / opt_auc); with ``conf=None`` the curve is the optimal one. With
    ``protocol.d1_auc`` and ``gt`` given, also the D1 columns of :func:`_d1_columns`.
    No pixel: ``{"n": 0, "skipped": True, ...None}``.
    """
    p = get_protocol(protocol)
    e, c, g = _check_inputs(err, conf, gt)
    if e.size == 0:
        return _empty_frame()
    crits = criteria(p)
    V = np.stack([criterion_values(e, k, g) for k in crits])
    cur, opt = _frame_curves(p, crits, V, e, c)
    out: Dict[str, object] = {"n": int(e.size), "skipped": False}
    for i, k in enumerate(crits):
        m = float(V[i].sum(dtype=np.float64) / V.shape[1])
        out.update(_criterion_columns(p, k, opt[i] if cur is None else cur[i], opt[i], m))
    dens = density_grid(p.density_steps)
    if p.thresholds == "prefix" and c is not None:
        out["ties_at_cuts"] = ties_at_cuts(c, np.floor(prefix_lengths(e.size, dens, p.prefix)))
    if p.d1_auc and g is not None:
        d1v = d1_indicator(e, g).astype(np.float32)
        d1c = (optimal_curve(d1v, dens, p.prefix) if c is None
               else roc_curve(d1v, c, dens, p.ties, p.prefix))
        eps = float(d1v.sum(dtype=np.float64) / d1v.size)
        out.update(_d1_columns(p, d1c, eps))
    if p.uncertainty_stats:
        out.update(_uncertainty_stats(e, c, p.inliers))
    return out


class CurveAccumulator:
    """Aggregates one (dataset, input, method) over frames under a protocol.

    ``add(err, conf, gt=None)`` once per frame (``conf=None`` for the optimal
    curve only; do not mix), frames in sorted frame-id order; ``result()``
    any time. Per-image pooling: mean of the per-frame scalars and curves
    (``ratio``: mean AUC / mean optimal AUC). Pooled: the exact curve over all
    pixels (see the module docstring); in "sort" tie mode the order is frame
    order, then pixel order in a frame; "numpy-argsort" concatenates every
    pixel in memory for numpy's sort, and so does the optimal curve of float64
    errors (float64 order keys). ``memory_budget``: bytes of pixel data
    kept in memory before spilling to ``.npy`` files in a private temporary
    folder under ``tmpdir`` (removed by :meth:`close`, at exit, or when the
    accumulator is collected).
    """

    def __init__(self, protocol, memory_budget: int = DEFAULT_MEMORY_BUDGET, tmpdir=None):
        self.protocol = get_protocol(protocol)
        self.criteria = criteria(self.protocol)
        self.memory_budget = int(memory_budget)
        self._tmpdir_parent = tmpdir
        self._spill_dir: Optional[str] = None
        self._finalizer = None
        self._chunks: List[tuple] = []   # ("mem", conf, err, gt, table) or ("npy", conf_path, err_path, gt_path, None)
        self._mem_bytes = 0
        self._frames: List[Dict[str, object]] = []
        self._with_conf: Optional[bool] = None
        self._with_gt: Optional[bool] = None
        self.n_pixels = 0
        self.n_frames = 0
        self.n_skipped = 0
        self.n_spilled = 0
        self._f64 = False

    # -- feeding ---------------------------------------------------------
    def add(self, err, conf=None, gt=None, table=None) -> None:
        """Add one frame's evaluated pixels (1-D ``err`` px, ``conf`` or None, ``gt`` px for D1);
        or, instead of ``conf``, the method's tie ``table`` on the frame
        (:class:`confbench.results.store.Table`, pooled protocols with exact ties only)."""
        e, c, g = _check_inputs(err, conf, gt)
        if table is not None and (c is not None or self.protocol.pooling != "pooled" or self.protocol.ties != "exact"):
            raise InputError("CurveAccumulator: a tie table replaces conf, under pooled exact-ties protocols only")
        with_conf = c is not None or table is not None
        if self._with_conf is None:
            self._with_conf = with_conf
        elif self._with_conf != with_conf:
            raise InputError("CurveAccumulator: every frame must come with a confidence, or none "
                             "(conf=None accumulates the optimal curve only)")
        if self._with_gt is None:
            self._with_gt = g is not None
        elif self._with_gt != (g is not None):
            raise InputError("CurveAccumulator: pass gt for every frame or for none (D1 figures)")
        if g is None and _needs_gt(self.protocol):
            raise InputError("CurveAccumulator: the protocol has a D1 criterion; pass gt for every frame")
        if e.size == 0:
            self.n_skipped += 1
            return
        if table is not None and int(table.counts.sum()) != e.size:
            raise InputError(f"CurveAccumulator: the tie table counts {int(table.counts.sum())} pixels, err has {e.size}")
        self.n_frames += 1
        self.n_pixels += e.size
        if self.protocol.pooling == "per-image":
            r = frame_result(e, c, self.protocol, gt=g)
            self._frames.append({k: v for k, v in r.items() if k != "skipped"})
            return
        self._f64 |= e.dtype == np.float64
        nbytes = sum(a.nbytes for a in (e, c, g) if a is not None)
        if table is not None or self._mem_bytes + nbytes <= self.memory_budget:
            self._chunks.append(("mem", c, e, g, table))
            self._mem_bytes += nbytes
        else:
            self._chunks.append(self._spill(c, e, g))

    def _spill(self, c, e, g) -> tuple:
        if self._spill_dir is None:
            self._spill_dir = tempfile.mkdtemp(prefix="confbench-acc-", dir=self._tmpdir_parent)
            self._finalizer = weakref.finalize(self, shutil.rmtree, self._spill_dir, True)
        i = len(self._chunks)
        paths = []
        for tag, arr in (("conf", c), ("err", e), ("gt", g)):
            if arr is None:
                paths.append(None)
                continue
            path = os.path.join(self._spill_dir, f"{i:06d}_{tag}.npy")
            np.save(path, arr)
            paths.append(path)
        self.n_spilled += 1
        return ("npy", *paths, None)

    def _raw(self) -> Iterator[tuple]:
        """(conf, err, gt, table) per frame, in the order added."""
        for kind, c, e, g, t in self._chunks:
            if kind == "npy":
                c = np.load(c) if c is not None else None
                e = np.load(e)
                g = np.load(g) if g is not None else None
            yield c, e, g, t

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
    def _per_image_result(self, base: Dict[str, object]) -> Dict[str, object]:
        fr = self._frames
        keys = [k for k in fr[0] if all(k in f for f in fr)]
        for k in keys:
            v0 = fr[0][k]
            if k.endswith("curve"):
                base[k] = np.mean([f[k] for f in fr], axis=0)
            elif isinstance(v0, (bool, np.bool_)):
                continue
            elif isinstance(v0, (int, float, np.integer, np.floating)) and k != "n":
                base[k] = float(np.mean([f[k] for f in fr]))
        for k in self.criteria:
            a, o = base[k.suffix("auc")], base[k.suffix("opt_auc")]
            base[k.suffix("ratio")] = auc_ratio(a, o)
        if "ties_at_cuts" in keys:
            base["ties_at_cuts"] = int(sum(f["ties_at_cuts"] for f in fr))
        base["mean_pooled"] = float(sum(f["mean"] * f["n"] for f in fr) / self.n_pixels)
        return base

    def result(self) -> Dict[str, object]:
        """Keys as :func:`frame_result` (``curve``/``opt_curve`` float64, steps+1 points, metric
        units; ``auc``/``opt_auc`` × scale; ``ratio``; ``mean``; extra criteria, baselines,
        statistics as the protocol asks) plus ``n_pixels``, ``n_frames``, ``n_skipped``,
        ``pooling``. No frame: curves and AUCs are None."""
        p = self.protocol
        dens = density_grid(p.density_steps)
        base = {"pooling": p.pooling, "protocol": p.name, "densities": dens,
                "n_pixels": int(self.n_pixels), "n_frames": int(self.n_frames),
                "n_skipped": int(self.n_skipped)}
        if self.n_frames == 0:
            base.update(curve=None, auc=None, opt_curve=None, opt_auc=None, ratio=None, mean=None)
            return base
        if p.pooling == "per-image":
            return self._per_image_result(base)
        red = Reduction(lambda _: ((e, c, g, t) for c, e, g, t in self._raw()), [None])
        base.update(pooled_result(p, red, bool(self._with_conf), bool(self._with_gt)))
        return base
