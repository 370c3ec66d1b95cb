"""The pooled result of one (dataset, input, method) from a :class:`~confbench.metrics.reduction.Reduction`
over its frames: what :meth:`confbench.metrics.pooling.CurveAccumulator.result` returns for pooled
protocols, computed from in-memory chunks, spilled files or a results store alike.

The optimum (curves of the true errors, means, D1 rate) depends on the frames only, not on the
method: :func:`pooled_optimum` computes it once and every method pooled over the same frames
reuses it.
"""
from __future__ import annotations

from typing import Dict, List, NamedTuple, Optional

import numpy as np

from .criteria import Criterion, criteria, criterion_values
from .protocol import Protocol
from .reduction import Reduction, value_rows
from .roc import (_curve_from_sums, auc_ratio, curve_area, density_grid, optimal_bad_auc_closed_form,
                  optimal_curve, prefix_lengths, ties_at_cuts)
from .selection import stream_prefix_sums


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


def _d1_columns(p: Protocol, d1c, eps: float) -> Dict[str, object]:
    """SEDNet's density-D1 figure (``protocol.d1_auc``) under the criterion names of ``d1``:
    ``auc_d1``, ``opt_auc_d1`` (closed form eps + (1 - eps) ln(1 - eps)), ``ratio_d1``, ``mean_d1``
    (the D1 rate of all evaluated pixels), ``d1_curve``."""
    a = curve_area(d1c, p.density_steps, "prefix", p.density_zero) * p.scale
    o = optimal_bad_auc_closed_form(eps) * p.scale
    return {"auc_d1": a, "opt_auc_d1": o, "ratio_d1": auc_ratio(a, o), "mean_d1": eps,
            "d1_curve": np.asarray(d1c, dtype=np.float64)}


def _pooled_stats(k: float, raw, with_conf: bool) -> Dict[str, float]:
    """SEDNet's statistics over pooled pixels; ``raw()`` yields (conf, err, gt) per frame."""
    n, sx = 0, 0.0
    for c, e, g in raw():
        n += e.size
        sx += float(e.sum(dtype=np.float64))
    mu = sx / n
    sq = 0.0
    for c, e, g in raw():
        sq += float(np.sum((e.astype(np.float64) - mu) ** 2))
    sd = float(np.sqrt(sq / n))
    soft = hard = 0
    for c, e, g in raw():
        x = e.astype(np.float64)
        soft += int(np.sum(np.abs(x - mu) < k * sd))
        hard += int(np.sum(x < k))
    out = {"inlier_share_soft": soft / n, "inlier_share_hard": hard / n}
    if not with_conf:
        return out
    m, sS, sX, nonfin = 0, 0.0, 0.0, 0
    for c, e, g in raw():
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
    for c, e, g in raw():
        fin = np.isfinite(c)
        S = -c[fin].astype(np.float64)
        X = e[fin].astype(np.float64)
        sss += float(np.sum((S - mS) ** 2))
        sxx += float(np.sum((X - mX) ** 2))
        ssx += float(np.sum((S - mS) * (X - mX)))
        sm += float(np.sum(np.abs(X - S)))
    mm = sm / m
    smm = 0.0
    for c, e, g in raw():
        fin = np.isfinite(c)
        smm += float(np.sum((np.abs(e[fin].astype(np.float64) + c[fin].astype(np.float64)) - mm) ** 2))
    den = np.sqrt(sss * sxx)
    out.update(pearson=float(ssx / den) if den > 0 else float("nan"),
               abs_epe_minus_s_mean=mm, abs_epe_minus_s_std=float(np.sqrt(smm / m)))
    return out




class Optimum(NamedTuple):
    """The frame-only part of a pooled result: pixels ``n``, per-criterion value sums, the D1
    count, the optimal curves per criterion and of the D1 row (None without D1)."""

    n: int
    sums: np.ndarray
    d1_bad: float
    opts: List[np.ndarray]
    d1_opt: Optional[np.ndarray]


def _pass_totals(parts, protocol, with_d1: bool) -> dict:
    C = len(criteria(protocol))
    out = {"n": np.zeros(1, dtype=np.int64), "sums": np.zeros(C), "d1": np.zeros(1), "f64": np.zeros(1, dtype=np.int64)}
    for p in parts:
        e, g = p[0], p[2]
        v = value_rows(protocol, e, g, with_d1)
        out["n"][0] += e.size
        out["sums"] += v[:C].sum(axis=1, dtype=np.float64)
        if with_d1:
            out["d1"][0] += float(v[C].sum(dtype=np.float64))
        out["f64"][0] += int(e.dtype == np.float64)
    return out


def pooled_optimum(protocol, red: Reduction, with_d1: bool) -> Optimum:
    """The optimum of the frames of ``red`` (whose frame parts carry the errors)."""
    p = protocol
    tot = red.totals(_pass_totals, p, with_d1)
    n = int(tot["n"][0])
    dens = density_grid(p.density_steps)
    lengths = prefix_lengths(n, dens, p.prefix)
    opts = []
    for i, k in enumerate(criteria(p)):
        if tot["f64"][0]:   # float64 errors: order keys are float64 too, sorted in memory (no float32 radix)
            v = np.concatenate([criterion_values(q[0], k, q[2]) for q in red.parts()])
            opts.append(optimal_curve(v, dens, p.prefix))
            continue
        r = red.for_optimum(p, i)
        opts.append(_curve_from_sums(lambda ks, r=r: stream_prefix_sums(r, n, 1, ks, "exact"), lengths, dens)[0])
    d1_opt = None
    if with_d1:
        r = red.for_optimum(p, -1)
        d1_opt = _curve_from_sums(lambda ks: stream_prefix_sums(r, n, 1, ks, "exact"), lengths, dens)[0]
    return Optimum(n, tot["sums"], float(tot["d1"][0]), opts, d1_opt)


def pooled_result(protocol, red: Reduction, with_conf: bool, with_gt: bool,
                  optimum: Optional[Optimum] = None) -> Dict[str, object]:
    """The pooled result keys of :meth:`CurveAccumulator.result` (curves, AUCs, ratios, means,
    baselines, ``ties_at_cuts``, D1 columns, uncertainty statistics) over the frames of ``red``;
    ``optimum`` from :func:`pooled_optimum` of the same frames, or computed here."""
    p = protocol
    with_d1 = bool(p.d1_auc and with_gt)
    opt = optimum or pooled_optimum(p, red, with_d1)
    n = opt.n
    dens = density_grid(p.density_steps)
    lengths = prefix_lengths(n, dens, p.prefix)
    C = len(criteria(p))
    base: Dict[str, object] = {}
    cur_all = None
    info: Dict[str, np.ndarray] = {}
    if with_conf:
        r = red.for_method(p, with_d1)
        cur_all = _curve_from_sums(lambda ks: stream_prefix_sums(r, n, C + int(with_d1), ks, p.ties, info),
                                   lengths, dens)
    for i, k in enumerate(criteria(p)):
        cur = opt.opts[i] if cur_all is None else cur_all[i]
        base.update(_criterion_columns(p, k, cur, opt.opts[i], opt.sums[i] / n))
    if cur_all is not None:
        if info:
            want = np.unique(np.floor(lengths[lengths >= 1]).astype(np.int64))
            sel = np.isin(info["pos_k"], want)
            base["ties_at_cuts"] = int(np.sum((info["pos_k"] - info["c_gt"] < info["c_eq"])[sel]))
        else:   # numpy-argsort: count on the concatenated confidences
            conf_all = np.concatenate([q[1] for q in red.parts()])
            base["ties_at_cuts"] = ties_at_cuts(conf_all, np.floor(lengths))
    if with_d1:
        d1c = cur_all[C] if cur_all is not None else opt.d1_opt
        base.update(_d1_columns(p, d1c, opt.d1_bad / n))
    if p.uncertainty_stats:
        base.update(_pooled_stats(p.inliers, lambda: ((q[1], q[0], q[2]) for q in red.parts()), with_conf))
    return base

