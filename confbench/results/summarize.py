"""Aggregation: the stored (task, method) results of a run's manifest -> per_frame.csv,
summary.csv, curves.npz, then the statistics step (statistics.json).

Only the (task, method) pairs the run planned are read (the manifest in run.json), so results
left in the folder by an earlier configuration never leak into the tables. Pooled protocols
rebuild each (dataset, input, method) curve from the saved pixels with a
:class:`~confbench.metrics.pooling.CurveAccumulator` (bounded memory, spilling to disk);
per-image protocols average the per-frame figures. Every scalar the metrics return becomes a
column (:func:`confbench.results.records.scalar_results`), under one naming scheme.
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

from ..atomic import atomic_write_text, atomic_write_with
from .folder import iter_tasks, read_run_json, sanitize_paths
from .records import OPTIMAL, curve_results, scalar_results

PER_FRAME_COLUMNS = ["dataset", "input", "frame", "method", "family", "status", "reason", "height", "width",
                     "n_gt", "n_eval", "coverage", "input_epe", "input_bad3", "input_d1", "auc", "opt_auc",
                     "ratio", "time_ms", "cpu_ms", "ms_per_mp", "time_min_ms", "time_max_ms", "input_file", "optional_used"]
SUMMARY_COLUMNS = ["dataset", "input", "method", "family", "n_frames", "n_skipped", "n_pixels", "coverage",
                   "input_epe", "input_bad3", "input_d1", "auc", "opt_auc", "ratio", "ms_per_mp"]


def summarize(out, statistics: bool = True, progress: bool = False, n_boot: Optional[int] = None,
              pool=None) -> None:
    """(Re)build per_frame.csv, summary.csv and curves.npz from the stored results of the manifest,
    then (``statistics``) the bootstrap intervals and significance tests (statistics.json).

    Pooled curves stream from the store one frame at a time (exact, bounded memory); ``pool``
    (None: serial, in this process) is a :class:`confbench.results.dask_pool.DaskPool` that runs
    the same passes as a cluster job. ``n_boot``: bootstrap resamples (None: the run's configured
    number, else 1000)."""
    from ..metrics.protocol import Protocol
    from ..metrics.roc import density_grid

    out = Path(out)
    meta = read_run_json(out)
    protocol = Protocol.from_dict(meta["protocol"])
    rows, per_frame_curves = _collect_rows(out, meta, pooled=protocol.pooling == "pooled")
    pf = _write_per_frame(out, rows)
    summary, curves = [], {}
    order = meta.get("method_order", [])
    for (ds, inp), sub in pf.groupby(["dataset", "input"], sort=True):
        entries, crv = _summarize_pair(out, meta, protocol, ds, inp, sub, order, per_frame_curves, pool)
        summary += entries
        curves.update(crv)
    _write_summary(out, summary)
    curves["__densities__"] = np.asarray(density_grid(protocol.density_steps), dtype=np.float64)
    atomic_write_with(out / "curves.npz", lambda b: np.savez(b, **curves))
    if statistics:
        from .statistics import compute_statistics

        n = n_boot or int((meta.get("config") or {}).get("n_boot") or 1000)
        compute_statistics(out, n_boot=n, progress=progress, pool=pool)


def _collect_rows(out: Path, meta: dict, pooled: bool):
    """Every stored row of the manifest, and (per-image protocols) the per-frame curves by key."""
    rows: List[dict] = []
    curves: Dict[tuple, List[list]] = {}
    for t, frec, mrecs in iter_tasks(out, meta):
        if frec is None:
            continue
        rows.append(frec.row)
        if not pooled and frec.status == "ok":
            curves.setdefault((t["dataset"], t["input"], OPTIMAL), []).append(frec.curves.get("curve"))
        for label in t["methods"]:
            rec = mrecs.get(label)
            if rec is None:
                continue
            rows.append(rec.row)
            if not pooled and rec.status == "ok":
                for name, c in rec.curves.items():
                    curves.setdefault((t["dataset"], t["input"], label, name), []).append(c)
    return rows, curves


def _write_per_frame(out: Path, rows: List[dict]):
    import pandas as pd

    extra = sorted({k for r in rows for k in r} - set(PER_FRAME_COLUMNS) - {"host"})
    cols = PER_FRAME_COLUMNS + extra
    pf = pd.DataFrame([[r.get(c, np.nan) for c in cols] for r in rows], columns=cols)
    pf["reason"] = [sanitize_paths(x, out) if isinstance(x, str) else x for x in pf["reason"]]
    pf = pf.sort_values(["dataset", "input", "frame", "method"], kind="mergesort")
    atomic_write_text(out / "per_frame.csv", pf.to_csv(index=False, float_format="%.17g", lineterminator="\n"))
    return pf


def _write_summary(out: Path, summary: List[dict]) -> None:
    import pandas as pd

    sm_extra = sorted({k for r in summary for k in r} - set(SUMMARY_COLUMNS))
    sm = pd.DataFrame(summary, columns=SUMMARY_COLUMNS + sm_extra)
    atomic_write_text(out / "summary.csv", sm.to_csv(index=False, float_format="%.17g", lineterminator="\n"))


def _input_figures(sub, pooled: bool) -> dict:
    """The input network's EPE / bad-3 / D1 and coverage over the evaluated frames of one pair
    (pooled protocols weight frames by their evaluated pixels)."""
    frame_ok = sub[(sub.method == OPTIMAL) & (sub.status == "ok")]
    n_eval = frame_ok.n_eval.sum()
    cols = ("input_epe", "input_bad3", "input_d1")
    if pooled and n_eval > 0:
        w = frame_ok.n_eval / n_eval
        vals = [float((frame_ok[c] * w).sum()) for c in cols]
    else:
        vals = [float(frame_ok[c].mean()) if len(frame_ok) else np.nan for c in cols]
    cov = float(frame_ok.n_eval.sum() / frame_ok.n_gt.sum()) if len(frame_ok) and frame_ok.n_gt.sum() else np.nan
    return {"coverage": cov, **dict(zip(cols, vals))}


def _summarize_pair(out, meta, protocol, ds, inp, sub, order, per_frame_curves, pool):
    """Summary entries and curves of one (dataset, input) pair, the optimum first."""
    pooled = protocol.pooling == "pooled"
    optima: dict = {}      # frames -> their optimum, shared by every method pooled over them
    figures = _input_figures(sub, pooled)
    present = list(dict.fromkeys(sub.method))
    methods = [OPTIMAL] + [m for m in order if m in present] + [m for m in present if m not in order and m != OPTIMAL]
    entries, curves, opt_auc = [], {}, np.nan
    for meth in methods:
        ms = sub[sub.method == meth]
        ok = ms[ms.status == "ok"]
        if ok.empty and (ms.status == "unavailable").all():
            continue  # the method cannot run on this input at all: not a table entry
        fam = ok.family.iloc[0] if len(ok) else (ms.family.dropna().iloc[0] if ms.family.notna().any() else "")
        rec = {"dataset": ds, "input": inp, "method": meth, "family": fam, "n_frames": int(len(ok)),
               "n_skipped": int(len(ms) - len(ok)), "n_pixels": int(ok.n_eval.sum()), **figures}
        if ok.empty:
            entries.append({**rec, "auc": np.nan, "opt_auc": np.nan, "ratio": np.nan, "ms_per_mp": np.nan})
            continue
        if pooled:
            vals, main, crv = _pooled_entry(out, meta, protocol, ds, inp, meth, pool, optima)
        else:
            vals, main, crv = _per_image_entry(ok, ds, inp, meth, per_frame_curves)
        if meth == OPTIMAL:  # the optimum's AUC under every criterion is its optimal AUC
            vals.update({"auc" + k[len("opt_auc"):]: v for k, v in list(vals.items()) if k.startswith("opt_auc")})
            opt_auc = vals.get("auc", np.nan)
        _ratios(vals)
        vals.update(opt_auc=opt_auc, ratio=_ratio(vals.get("auc", np.nan), opt_auc),
                    ms_per_mp=float(ok.ms_per_mp.median()) if meth != OPTIMAL else np.nan)
        entries.append({**vals, **rec})
        if main is not None:
            curves[f"{ds}|{inp}|{meth}"] = np.asarray(main, dtype=np.float64)
        for name, c in crv.items():
            curves[f"{ds}|{inp}|{meth}|{name}"] = np.asarray(c, dtype=np.float64)
    return entries, curves


def _ratio(auc, opt) -> float:
    return auc / opt if opt and np.isfinite(opt) else np.nan


def _ratios(vals: dict) -> None:
    """Ratios of the aggregated AUCs of every extra criterion (never means of per-frame ratios)."""
    for k in list(vals):
        if k.startswith("ratio_") and f"auc_{k[6:]}" in vals and f"opt_auc_{k[6:]}" in vals:
            vals[k] = _ratio(vals[f"auc_{k[6:]}"], vals[f"opt_auc_{k[6:]}"])


def _pooled_entry(out, meta, protocol, ds, inp, meth, pool, optima):
    """Scalars, main curve and extra curves of one pooled entry, from the stored payloads."""
    from ..metrics.pooled import pooled_optimum, pooled_result
    from .folder import entry_frames, pooled_reduction
    from .store import needs_gt

    entries = entry_frames(out, ds, inp, meth, meta)
    with_gt = needs_gt(protocol, (meta.get("config") or {}).get("store", "exact"))
    frames = tuple(e[0] for e in entries)
    if not entries:
        return {"auc": np.nan}, None, {}
    red = pooled_reduction(out, entries, pool)
    if frames not in optima:
        optima[frames] = pooled_optimum(protocol, red, bool(protocol.d1_auc and with_gt))
    res = pooled_result(protocol, red, meth != OPTIMAL, with_gt, optima[frames])
    vals = scalar_results(res)
    crv = curve_results(res)
    main = crv.pop("opt_curve" if meth == OPTIMAL else "curve", None)
    crv.pop("curve" if meth == OPTIMAL else "opt_curve", None)
    return vals, main, crv


def _per_image_entry(ok, ds, inp, meth, per_frame_curves):
    """Means of the per-frame figures and curves of one per-image entry."""
    extra = [c for c in ok.columns if c not in PER_FRAME_COLUMNS and np.issubdtype(ok[c].dtype, np.number)]
    vals = {c: float(ok[c].mean()) for c in ["auc", "opt_auc"] + extra}
    key = (ds, inp, OPTIMAL) if meth == OPTIMAL else (ds, inp, meth, "curve")
    cs = per_frame_curves.get(key, [])
    main = np.mean(cs, axis=0).tolist() if cs else None
    crv = {}
    if meth != OPTIMAL:
        for k, cl in per_frame_curves.items():
            if k[:3] == (ds, inp, meth) and len(k) == 4 and k[3] not in ("curve", "opt_curve"):
                crv[k[3]] = np.mean(cl, axis=0).tolist()
    return vals, main, crv
