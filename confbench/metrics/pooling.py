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
from .criteria import Criterion, criteria
from .protocol import Protocol, get_protocol, prepare_confidence
from .selection import _stream_prefix_sums
from .roc import (_curve_from_sums, auc_ratio, curve_area, density_grid,
                  neg_percentile_curve, optimal_bad_auc_closed_form, optimal_curve, percentile_curve,
                  prefix_lengths, roc_curve, ties_at_cuts)

__all__ = ["frame_result", "CurveAccumulator", "metric_values", "criterion_values",
           "DEFAULT_MEMORY_BUDGET"]

DEFAULT_MEMORY_BUDGET = 256 * 2 ** 20  # bytes of pixel chunks kept in memory


def criterion_values(err, crit: Criterion, gt=None) -> np.ndarray:
    """Values averaged along a curve: ``err`` (px, its own float dtype) for "epe", the float32
    indicator ``err > tau`` for "bad", the float32 D1 indicator (needs ``gt``) for "d1"."""
    e = np.asarray(err).ravel()
    if crit.kind == "epe":
        return e
    if crit.kind == "bad":
        return (e > crit.tau).astype(np.float32)
    if gt is None:
        raise InputError(f"criterion '{crit.name}' needs the GT values at the evaluated pixels (gt=...)")
    return d1_indicator(e, np.asarray(gt).ravel()).astype(np.float32)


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


def _closed_optimum(p: Protocol, crit: Criterion, eps: float) -> Optional[float]:
    return None if crit.kind == "epe" else optimal_bad_auc_closed_form(min(max(eps, 0.0), 1.0)) * p.scale


def _random_auc(p: Protocol, mean: float) -> float:
    """Expected AUC of a uniformly random order: every prefix has the mean value (all pixels tied)."""
    cur = np.full(p.density_steps + 1, float(mean))
    cur[0] = 0.0
    return curve_area(cur, p.density_steps, p.thresholds, p.density_zero) * p.scale


def _criterion_columns(p: Protocol, crit: Criterion, cur, opt, mean: float) -> Dict[str, object]:
    """auc / opt_auc / ratio / mean / curves (+ baselines) of one criterion, under its key names."""
    area = lambda y: curve_area(y, p.density_steps, p.thresholds, p.density_zero) * p.scale  # noqa: E731
    a = area(cur)
    o_sorted = area(opt)
    o_closed = _closed_optimum(p, crit, mean)
    o = o_closed if p.optimum == "closed-form" else o_sorted
    out = {crit.suffix("auc"): a, crit.suffix("opt_auc"): o, crit.suffix("ratio"): auc_ratio(a, o),
           crit.suffix("mean"): float(mean), crit.curve_key("curve"): np.asarray(cur, dtype=np.float64),
           crit.curve_key("opt_curve"): np.asarray(opt, dtype=np.float64)}
    if p.baselines:
        out[crit.suffix("opt_auc_sorted")] = o_sorted
        if o_closed is not None:
            out[crit.suffix("opt_auc_closed")] = o_closed
        out[crit.suffix("random_auc")] = _random_auc(p, mean)
    return out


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


def _d1_columns(p: Protocol, d1c, eps: float) -> Dict[str, object]:
    """SEDNet's density-D1 figure (``protocol.d1_auc``) under the criterion names of ``d1``:
    ``auc_d1``, ``opt_auc_d1`` (closed form eps + (1 - eps) ln(1 - eps)), ``ratio_d1``, ``mean_d1``
    (the D1 rate of all evaluated pixels), ``d1_curve``."""
    a = curve_area(d1c, p.density_steps, "prefix", p.density_zero) * p.scale
    o = optimal_bad_auc_closed_form(eps) * p.scale
    return {"auc_d1": a, "opt_auc_d1": o, "ratio_d1": auc_ratio(a, o), "mean_d1": eps,
            "d1_curve": np.asarray(d1c, dtype=np.float64)}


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
        self._chunks: List[tuple] = []   # ("mem", conf, err, gt) or ("npy", conf_path, err_path, gt_path)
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
    def add(self, err, conf=None, gt=None) -> None:
        """Add one frame's evaluated pixels (1-D ``err`` px, ``conf`` or None, ``gt`` px for D1)."""
        e, c, g = _check_inputs(err, conf, gt)
        with_conf = c is not None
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
        self.n_frames += 1
        self.n_pixels += e.size
        if self.protocol.pooling == "per-image":
            r = frame_result(e, c, self.protocol, gt=g)
            self._frames.append({k: v for k, v in r.items() if k != "skipped"})
            return
        self._f64 |= e.dtype == np.float64
        nbytes = e.nbytes + (c.nbytes if c is not None else 0) + (g.nbytes if g is not None else 0)
        if self._mem_bytes + nbytes <= self.memory_budget:
            self._chunks.append(("mem", c, e, g))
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
        return ("npy", *paths)

    def _raw(self) -> Iterator[Tuple[Optional[np.ndarray], np.ndarray, Optional[np.ndarray]]]:
        for kind, c, e, g in self._chunks:
            if kind == "npy":
                c = np.load(c) if c is not None else None
                e = np.load(e)
                g = np.load(g) if g is not None else None
            yield c, e, g

    def _values(self, e, g, with_d1: bool) -> np.ndarray:
        rows = [criterion_values(e, k, g) for k in self.criteria]
        if with_d1:
            rows.append(d1_indicator(e, g).astype(np.float32))
        return np.stack(rows)

    def _iter(self, which, with_d1: bool = False) -> Iterator[Tuple[np.ndarray, np.ndarray]]:
        """Chunks (order key, values (C, m)) for the method ("method") or the optimum of
        criterion ``i`` (``("optimal", i)``; ``i = -1``: the legacy D1 row)."""
        for c, e, g in self._raw():
            if which == "method":
                yield c, self._values(e, g, with_d1)
            else:
                i = which[1]
                v = (d1_indicator(e, g).astype(np.float32) if i == -1
                     else criterion_values(e, self.criteria[i], g))
                yield -v, v[None, :]            # ascending true error (negation is exact)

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

    def _pooled_stats(self) -> Dict[str, float]:
        k = self.protocol.inliers
        n, sx = 0, 0.0
        for c, e, g in self._raw():
            n += e.size
            sx += float(e.sum(dtype=np.float64))
        mu = sx / n
        sq = 0.0
        for c, e, g in self._raw():
            sq += float(np.sum((e.astype(np.float64) - mu) ** 2))
        sd = float(np.sqrt(sq / n))
        soft = hard = 0
        for c, e, g in self._raw():
            x = e.astype(np.float64)
            soft += int(np.sum(np.abs(x - mu) < k * sd))
            hard += int(np.sum(x < k))
        out = {"inlier_share_soft": soft / n, "inlier_share_hard": hard / n}
        if not self._with_conf:
            return out
        m, sS, sX, nonfin = 0, 0.0, 0.0, 0
        for c, e, g in self._raw():
            fin = np.isfinite(c)
            nonfin += int((~fin).sum())
            m += int(fin.sum())
            sS += float(-c[fin].sum(dtype=np.float64))
            sX += float(e[fin].sum(dtype=np.float64))
        out["n_nonfinite_conf"] = nonfin
        if m == 0:
            return out
        mS, mX = sS / m, sX / m
        sss = sxx = ssx = sm = 0.0
        for c, e, g in self._raw():
            fin = np.isfinite(c)
            S = -c[fin].astype(np.float64)
            X = e[fin].astype(np.float64)
            sss += float(np.sum((S - mS) ** 2))
            sxx += float(np.sum((X - mX) ** 2))
            ssx += float(np.sum((S - mS) * (X - mX)))
            sm += float(np.sum(np.abs(X - S)))
        mm = sm / m
        smm = 0.0
        for c, e, g in self._raw():
            fin = np.isfinite(c)
            smm += float(np.sum((np.abs(e[fin].astype(np.float64) + c[fin].astype(np.float64)) - mm) ** 2))
        den = np.sqrt(sss * sxx)
        out.update(pearson=float(ssx / den) if den > 0 else float("nan"),
                   abs_epe_minus_s_mean=mm, abs_epe_minus_s_std=float(np.sqrt(smm / m)))
        return out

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
        n = self.n_pixels
        lengths = prefix_lengths(n, dens, p.prefix)
        with_d1 = bool(p.d1_auc and self._with_gt)
        C = len(self.criteria)
        opts = []
        f64 = self._f64
        for i in range(C):
            if f64:     # float64 errors: order keys are float64 too, sorted in memory (no float32 radix)
                v = np.concatenate([criterion_values(e, self.criteria[i], g) for _, e, g in self._raw()])
                opts.append(optimal_curve(v, dens, p.prefix))
                continue
            opts.append(_curve_from_sums(
                lambda ks, i=i: _stream_prefix_sums(lambda: self._iter(("optimal", i)), n, ks, "exact"),
                lengths, dens)[0])
        cur_all = None
        info: Dict[str, np.ndarray] = {}
        if self._with_conf:
            cur_all = _curve_from_sums(
                lambda ks: _stream_prefix_sums(lambda: self._iter("method", with_d1), n, ks, p.ties, info),
                lengths, dens)
        sums = np.zeros(C)
        d1_bad = 0.0
        for c, e, g in self._raw():
            v = self._values(e, g, with_d1)
            sums += v[:C].sum(axis=1, dtype=np.float64)
            if with_d1:
                d1_bad += float(v[C].sum(dtype=np.float64))
        for i, k in enumerate(self.criteria):
            cur = opts[i] if cur_all is None else cur_all[i]
            base.update(_criterion_columns(p, k, cur, opts[i], sums[i] / n))
        if cur_all is not None:
            if info:
                want = np.unique(np.floor(lengths[lengths >= 1]).astype(np.int64))
                sel = np.isin(info["pos_k"], want)
                base["ties_at_cuts"] = int(np.sum((info["pos_k"] - info["c_gt"] < info["c_eq"])[sel]))
            else:   # numpy-argsort: count on the concatenated confidences
                conf_all = np.concatenate([c for c, _, _ in self._raw()])
                base["ties_at_cuts"] = ties_at_cuts(conf_all, np.floor(lengths))
        if with_d1:
            if cur_all is not None:
                d1c = cur_all[C]
            else:
                d1c = _curve_from_sums(
                    lambda ks: _stream_prefix_sums(lambda: self._iter(("optimal", -1)), n, ks, "exact"),
                    lengths, dens)[0]
            eps = d1_bad / n
            base.update(_d1_columns(p, d1c, eps))
        if p.uncertainty_stats:
            base.update(self._pooled_stats())
        return base
