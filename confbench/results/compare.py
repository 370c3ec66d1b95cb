"""Compare two results folders: the same numbers apart from timings (serial vs parallel, a killed
and resumed run vs an uninterrupted one, a rerun)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

#: columns that legitimately differ between two runs of the same configuration
TIMING_COLUMNS = ("time_ms", "cpu_ms", "ms_per_mp", "time_min_ms", "time_max_ms", "shared_ms", "shared_with", "host")
KEY = ["dataset", "input", "frame", "method"]


def compare_folders(ref, out) -> dict:
    """per_frame.csv, summary.csv (timing columns dropped) and curves.npz of ``out`` against ``ref``.

    Returns per file ``{"identical", "rows", "differing_cells"}``, and for per_frame.csv rows lost,
    extra and differing by (dataset, input, frame, method); ``unreadable`` lists task files that
    cannot be read; ``identical`` is True when everything but timings agrees bit for bit."""
    from .csvread import read_results_csv

    ref, out = Path(ref), Path(out)
    res: dict = {"unreadable": []}
    for name in ("per_frame.csv", "summary.csv"):
        a = read_results_csv(ref / name)
        try:
            b = read_results_csv(out / name)
        except Exception as exc:  # a missing or corrupt file is a finding, not a crash
            res["unreadable"].append(f"{name}: {exc}")
            res[name] = {"rows": int(len(a)), "identical": False}
            continue
        drop = [c for c in TIMING_COLUMNS if c in a.columns]
        a, b = a.drop(columns=drop), b.drop(columns=[c for c in TIMING_COLUMNS if c in b.columns])
        same = list(a.columns) == list(b.columns) and a.shape == b.shape and a.equals(b)
        rec = {"rows": int(len(a)), "columns_compared": int(a.shape[1]), "identical": bool(same), "dropped": drop}
        if not same and a.shape == b.shape and list(a.columns) == list(b.columns):
            rec["differing_cells"] = int(((a != b) & ~(a.isna() & b.isna())).values.sum())
        if name == "per_frame.csv" and set(KEY) <= set(a.columns) and set(KEY) <= set(b.columns):
            a2, b2 = a.set_index(KEY), b.set_index(KEY)
            common = a2.index.intersection(b2.index)
            x, y = a2.loc[common].sort_index(), b2.loc[common].sort_index()
            cols = [c for c in x.columns if c in y.columns]
            diff = ~((x[cols] == y[cols]) | (x[cols].isna() & y[cols].isna()))
            res.update(rows_ref=len(a2), rows_out=len(b2), rows_lost=int(len(a2.index.difference(b2.index))),
                       rows_extra=int(len(b2.index.difference(a2.index))), rows_differing=int(diff.any(axis=1).sum()))
        res[name] = rec
    res["summary_equal"] = res["summary.csv"]["identical"]
    try:
        with np.load(ref / "curves.npz") as za, np.load(out / "curves.npz") as zb:
            same = sorted(za.files) == sorted(zb.files) and all(np.array_equal(za[k], zb[k], equal_nan=True)
                                                                 for k in za.files)
            res["curves.npz"] = {"keys": len(za.files), "identical": bool(same)}
    except Exception as exc:
        res["unreadable"].append(f"curves.npz: {exc}")
        res["curves.npz"] = {"identical": False}
    res["curves_equal"] = res["curves.npz"]["identical"]
    for p in sorted((out / "tasks").rglob("*")) if (out / "tasks").is_dir() else []:
        try:
            if p.suffix == ".json":
                json.loads(p.read_text())
            elif p.suffix == ".npz":
                with np.load(p) as z:
                    [z[k] for k in z.files]
        except Exception as exc:
            res["unreadable"].append(f"{p.name}: {exc}")
    res["identical"] = all(v["identical"] for k, v in res.items() if isinstance(v, dict) and "identical" in v) \
        and not res["unreadable"]
    return res
