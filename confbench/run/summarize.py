"""Aggregation: the stored (task, method) results of a run's manifest -> per_frame.csv,
summary.csv and curves.npz.

Only the (task, method) pairs the run planned are read (the manifest in run.json), so results
left in the folder by an earlier configuration never leak into the tables. Pooled protocols
rebuild each (dataset, input, method) curve from the saved pixels with a
:class:`~confbench.metrics.pooling.CurveAccumulator` (bounded memory, spilling to disk);
per-image protocols average the per-frame figures. Every scalar the metrics return becomes a
column (see :func:`confbench.run.execute.scalar_results`).
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

from ..atomic import atomic_write_text, atomic_write_with
from .execute import curve_results, scalar_results
from .plan import OPTIMAL
from .results import iter_pixels, iter_records, read_run_json, sanitize_paths

PER_FRAME_COLUMNS = ["dataset", "input", "frame", "method", "family", "status", "reason", "height", "width",
                     "n_gt", "n_eval", "coverage", "input_epe", "input_bad3", "input_d1", "auc", "opt_auc",
                     "ratio", "time_ms", "cpu_ms", "ms_per_mp", "input_file", "optional_used"]
SUMMARY_COLUMNS = ["dataset", "input", "method", "family", "n_frames", "n_skipped", "n_pixels", "coverage",
                   "input_epe", "input_bad3", "input_d1", "auc", "opt_auc", "ratio", "ms_per_mp"]


def summarize(out, memory_budget: Optional[int] = None) -> None:
    """(Re)build per_frame.csv, summary.csv and curves.npz from the stored results of the manifest.

    ``memory_budget``: bytes of pooled pixels kept in memory per curve before spilling to disk
    (None: ``pooling.DEFAULT_MEMORY_BUDGET``)."""
    import pandas as pd

    from ..metrics.protocol import Protocol
    from ..metrics.roc import density_grid

    out = Path(out)
    meta = read_run_json(out)
    if "manifest" not in meta:
        from ..errors import ConfigError

        raise ConfigError(f"{out} was written by an older confbench (results format {meta.get('format', '?')}, no "
                          f"manifest of its results): its tables can still be printed ('confbench table'), but to "
                          f"summarize it again rerun 'confbench run --out {out}' with its configuration")
    protocol = Protocol.from_dict(meta["protocol"])
    rows: List[dict] = []
    per_frame_curves: Dict[tuple, List[list]] = {}
    pooled = protocol.pooling == "pooled"
    for t, frec, mrecs in iter_records(out, meta):
        if frec is None:
            continue
        rows.append(frec["row"])
        if not pooled and frec["row"].get("status") == "ok":
            per_frame_curves.setdefault((t["dataset"], t["input"], OPTIMAL), []).append(frec["curves"].get("curve"))
        for label in t["methods"]:
            rec = mrecs.get(label)
            if rec is None:
                continue
            rows.append(rec["row"])
            if not pooled and rec["row"].get("status") == "ok":
                for name, c in rec.get("curves", {}).items():
                    per_frame_curves.setdefault((t["dataset"], t["input"], label, name), []).append(c)
    extra = sorted({k for r in rows for k in r} - set(PER_FRAME_COLUMNS) - {"host"})
    cols = PER_FRAME_COLUMNS + extra
    pf = pd.DataFrame([[r.get(c, np.nan) for c in cols] for r in rows], columns=cols)
    pf["reason"] = [sanitize_paths(x, out) if isinstance(x, str) else x for x in pf["reason"]]
    pf = pf.sort_values(["dataset", "input", "frame", "method"], kind="mergesort")
    atomic_write_text(out / "per_frame.csv", pf.to_csv(index=False, float_format="%.17g", lineterminator="\n"))

    order = meta.get("method_order", [])
    summary, curves = [], {}
    for (ds, inp), sub in pf.groupby(["dataset", "input"], sort=True):
        frame_ok = sub[(sub.method == OPTIMAL) & (sub.status == "ok")]
        n_eval = frame_ok.n_eval.sum()
        if pooled and n_eval > 0:
            w = frame_ok.n_eval / n_eval
            epe, bad3, d1 = (float((frame_ok[c] * w).sum()) for c in ("input_epe", "input_bad3", "input_d1"))
        else:
            epe, bad3, d1 = (float(frame_ok[c].mean()) if len(frame_ok) else np.nan
                             for c in ("input_epe", "input_bad3", "input_d1"))
        cov = float(frame_ok.n_eval.sum() / frame_ok.n_gt.sum()) if len(frame_ok) and frame_ok.n_gt.sum() else np.nan
        present = list(dict.fromkeys(sub.method))
        methods = [OPTIMAL] + [m for m in order if m in present] + [m for m in present if m not in order and m != OPTIMAL]
        opt_auc = np.nan
        for meth in methods:
            ms = sub[sub.method == meth]
            ok = ms[ms.status == "ok"]
            if ok.empty and (ms.status == "unavailable").all():
                continue  # the method cannot run on this input at all: not a table entry
            fam = ok.family.iloc[0] if len(ok) else (ms.family.dropna().iloc[0] if ms.family.notna().any() else "")
            rec = {"dataset": ds, "input": inp, "method": meth, "family": fam, "n_frames": int(len(ok)),
                   "n_skipped": int(len(ms) - len(ok)), "n_pixels": int(ok.n_eval.sum()), "coverage": cov,
                   "input_epe": epe, "input_bad3": bad3, "input_d1": d1}
            if ok.empty:
                summary.append({**rec, "auc": np.nan, "opt_auc": np.nan, "ratio": np.nan, "ms_per_mp": np.nan})
                continue
            if pooled:
                res = _pooled(out, protocol, ds, inp, meth, memory_budget)
                vals = scalar_results(res)
                if meth == OPTIMAL:
                    vals["auc"] = vals.get("opt_auc", np.nan)
                crv = curve_results(res)
                main = crv.pop("opt_curve" if meth == OPTIMAL else "curve", None)
                if meth == OPTIMAL:
                    crv.pop("curve", None)
                else:
                    crv.pop("opt_curve", None)
            else:
                num = [c for c in extra if c in ok and np.issubdtype(ok[c].dtype, np.number)]
                vals = {c: float(ok[c].mean()) for c in ["auc", "opt_auc"] + num if c in ok}
                cs = per_frame_curves.get((ds, inp, OPTIMAL) if meth == OPTIMAL else (ds, inp, meth, "curve"), [])
                main = np.mean(cs, axis=0).tolist() if cs else None
                crv = {}
                if meth != OPTIMAL:
                    for key, cl in per_frame_curves.items():
                        if key[:3] == (ds, inp, meth) and len(key) == 4 and key[3] not in ("curve", "opt_curve"):
                            crv[key[3]] = np.mean(cl, axis=0).tolist()
            if meth == OPTIMAL:  # the optimum's AUC under every criterion is its optimal AUC
                for k in list(vals):
                    if k.endswith("_opt_auc"):       # d1_opt_auc -> d1_auc
                        vals[k[: -len("_opt_auc")] + "_auc"] = vals[k]
                    elif k.startswith("opt_auc_"):   # opt_auc_bad3 -> auc_bad3
                        vals["auc_" + k[len("opt_auc_"):]] = vals[k]
            for k in list(vals):  # ratios of the aggregated AUCs, not means of per-frame ratios
                if k.startswith("ratio_") and f"auc_{k[6:]}" in vals and f"opt_auc_{k[6:]}" in vals:
                    o = vals[f"opt_auc_{k[6:]}"]
                    vals[k] = vals[f"auc_{k[6:]}"] / o if o and np.isfinite(o) else np.nan
            auc = vals.get("auc", np.nan)
            if meth == OPTIMAL:
                opt_auc = auc
            vals.update(auc=auc, opt_auc=opt_auc,
                        ratio=auc / opt_auc if opt_auc and np.isfinite(opt_auc) else np.nan,
                        ms_per_mp=float(ok.ms_per_mp.median()) if meth != OPTIMAL else np.nan)
            summary.append({**vals, **rec})
            if main is not None:
                curves[f"{ds}|{inp}|{meth}"] = np.asarray(main, dtype=np.float64)
            for name, c in crv.items():
                curves[f"{ds}|{inp}|{meth}|{name}"] = np.asarray(c, dtype=np.float64)
    sm_extra = sorted({k for r in summary for k in r} - set(SUMMARY_COLUMNS))
    sm = pd.DataFrame(summary, columns=SUMMARY_COLUMNS + sm_extra)
    atomic_write_text(out / "summary.csv", sm.to_csv(index=False, float_format="%.17g", lineterminator="\n"))
    curves["__densities__"] = np.asarray(density_grid(protocol.density_steps), dtype=np.float64)
    atomic_write_with(out / "curves.npz", lambda b: np.savez(b, **curves))


def _pooled(out: Path, protocol, ds: str, inp: str, meth: str, memory_budget: Optional[int]) -> dict:
    from ..metrics.pooling import CurveAccumulator

    acc = CurveAccumulator(protocol) if memory_budget is None else CurveAccumulator(protocol, memory_budget=memory_budget)
    try:
        for _, err, conf, gt in iter_pixels(out, ds, inp, meth):
            acc.add(err, conf, gt=gt)
        return acc.result()
    finally:
        acc.close()
