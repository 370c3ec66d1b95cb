"""The statistics step: bootstrap intervals of every Table II entry and best-vs-runner-up tests,
computed once from a summarized results folder and stored in ``statistics.json``.

:func:`auc_intervals` gives, per (dataset, input, method) of summary.csv, the bootstrap interval
of an AUC column over frames (:mod:`confbench.metrics.stats`): per-image protocols from the
per-frame AUCs of per_frame.csv, pooled protocols by recomputing the pooled curve from the saved
pixels or tie tables (:func:`confbench.results.folder.iter_parts`). :func:`best_vs_runner_up` compares the two
lowest AUCs of a (dataset, input) row on the same frames (paired bootstrap + Wilcoxon over
per-frame AUCs). :func:`compute_statistics` stores both for the primary criterion (and intervals
for every extra one), keyed on summary.csv's content; renderers only read them
(:func:`read_statistics`), so every table is a pure function of stored data.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

from ..atomic import atomic_write_text
from ..errors import ConfigError
from ..metrics.info import METRIC_INFO
from ..metrics.protocol import Protocol
from ..metrics.stats import DEFAULT_BOOT, DEFAULT_SEED, bootstrap_mean, bootstrap_pooled, paired_bootstrap, wilcoxon_p
from .folder import iter_parts, method_order, read_run_json
from .records import OPTIMAL

STATISTICS_FILE = "statistics.json"
STATISTICS_FORMAT = 1


def _summary_hash(out: Path) -> str:
    return hashlib.sha256((out / "summary.csv").read_bytes()).hexdigest()


def frames_of(out, ds: str, inp: str, meth: str, meta: dict, pool=None, cache: Optional[dict] = None):
    """``([(frame_id, (err, conf, gt, table))], note)`` of one entry, for the bootstrap: every
    pixel, or binned frames for large entries under exact ties (:mod:`confbench.results.replicates`;
    ``note`` says so). ``cache`` keeps binned frames (small) for a second use."""
    from .replicates import replicate_frames

    protocol = Protocol.from_dict(meta["protocol"])
    if protocol.ties != "exact" or protocol.thresholds != "prefix":
        return [(p.frame, (p.err, p.conf, p.gt, p.table)) for p in iter_parts(out, ds, inp, meth, meta)], None
    key = (ds, inp, meth)
    if cache is not None and key in cache:
        return cache[key]
    got = replicate_frames(out, ds, inp, meth, meta, protocol, pool=pool)
    if cache is not None and got[1] is not None:
        cache[key] = got
    return got


def auc_intervals(out, meta: dict, pf, sm, n_boot: int = DEFAULT_BOOT, seed: int = DEFAULT_SEED,
                  level: float = 0.95, column: str = "auc", progress: bool = False, pool=None,
                  cache: Optional[dict] = None) -> Dict[Tuple[str, str, str], dict]:
    """``{(dataset, input, method): {"est", "se", "lo", "hi", "n_boot", "n_frames"}}`` of ``column``
    (``auc`` or an extra criterion's ``auc_<name>``; pooled intervals exist for the primary
    criterion only). Entries with fewer than 2 frames have no interval (lo = hi = NaN)."""
    out = Path(out)
    protocol = Protocol.from_dict(meta["protocol"])
    res = {}
    rows = list(sm[sm.n_frames > 0].itertuples())
    it = rows
    if progress:
        from tqdm import tqdm

        it = tqdm(rows, desc="bootstrap intervals", unit="entry", leave=False, disable=None)  # no bar off a terminal
    for r in it:
        ds, inp, meth = str(r.dataset), str(r.input), str(r.method)
        ok = pf[(pf.dataset == ds) & (pf.input == inp) & (pf.method == meth) & (pf.status == "ok")]
        n = len(ok)
        if n < 2 or column not in ok:
            res[(ds, inp, meth)] = {"est": float(getattr(r, column, np.nan)) if hasattr(r, column) else np.nan,
                                    "se": np.nan, "lo": np.nan, "hi": np.nan, "n_boot": 0, "n_frames": n}
            continue
        if protocol.pooling == "per-image" or column != "auc":
            iv = bootstrap_mean(ok[column].to_numpy(dtype=float), n_boot, seed, level)
            if protocol.pooling == "pooled":
                iv["note"] = "mean of per-frame values (pooled interval only for the primary criterion)"
        else:
            got, note = frames_of(out, ds, inp, meth, meta, pool, cache)
            frames = [f for _, f in got]
            if len(frames) < 2:
                res[(ds, inp, meth)] = {"est": float(r.auc), "se": np.nan, "lo": np.nan, "hi": np.nan,
                                        "n_boot": 0, "n_frames": len(frames)}
                continue
            iv = bootstrap_pooled(frames, protocol, n_boot, seed, level)
            if note:      # the point estimate is the exact pooled AUC; the bins' own is kept beside it
                iv.update(note=note, binned_est=iv["est"], est=float(r.auc))
        iv["n_frames"] = n
        res[(ds, inp, meth)] = iv
    return res


def best_vs_runner_up(out, meta: dict, pf, ds: str, inp: str, best: str, second: str,
                      n_boot: int = DEFAULT_BOOT, seed: int = DEFAULT_SEED, level: float = 0.95,
                      pool=None, cache: Optional[dict] = None) -> Optional[dict]:
    """Paired comparison of ``best`` against ``second`` on their common frames: ``{"diff", "lo",
    "hi", "p_boot", "p_wilcoxon", "n_frames", "significant"}`` (significant: the bootstrap interval
    of best - second lies below 0 AND the Wilcoxon p is below 1 - level; with few frames the
    signed-rank test cannot reach that, so nothing is called significant on 2-4 frames) or None
    with fewer than 2 common frames."""
    out = Path(out)
    protocol = Protocol.from_dict(meta["protocol"])
    sub = pf[(pf.dataset == ds) & (pf.input == inp) & (pf.status == "ok")]
    a = sub[sub.method == best].set_index("frame").auc
    b = sub[sub.method == second].set_index("frame").auc
    common = sorted(set(a.index) & set(b.index))
    if len(common) < 2:
        return None
    if protocol.pooling == "per-image":
        r = paired_bootstrap(a[common].to_numpy(float), b[common].to_numpy(float), None, n_boot, seed, level)
    else:
        fa = dict(frames_of(out, ds, inp, best, meta, pool, cache)[0])
        fb = dict(frames_of(out, ds, inp, second, meta, pool, cache)[0])
        fr = [f for f in common if f in fa and f in fb]
        if len(fr) < 2:
            return None
        r = paired_bootstrap([fa[f] for f in fr], [fb[f] for f in fr], protocol, n_boot, seed, level)
    pw = wilcoxon_p(a[common].to_numpy(float), b[common].to_numpy(float))
    return {"diff": r["est"], "lo": r["lo"], "hi": r["hi"], "p_boot": r["p"], "p_wilcoxon": pw,
            "n_frames": len(common), "significant": bool(r["hi"] < 0 and np.isfinite(pw) and pw < 1 - level)}


def best_two(values: Dict[str, float]) -> Tuple[Optional[str], Optional[str]]:
    """The best and runner-up labels of finite AUCs, in the metric's direction (ties: first listed)."""
    vals = {m: v for m, v in values.items() if v is not None and np.isfinite(v)}
    if not vals:
        return None, None
    order = sorted(vals, key=vals.get, reverse=METRIC_INFO["auc"]["higher_is_better"])
    return order[0], (order[1] if len(order) > 1 else None)


def extra_criteria(meta: dict) -> List[str]:
    """The protocol's extra criteria (each gets its own Table II); SEDNet's D1 figure counts as d1."""
    from ..metrics.criteria import criteria

    p = Protocol.from_dict(meta["protocol"])
    return [c.name for c in criteria(p)[1:]] + (["d1"] if p.d1_auc else [])


@dataclass
class Statistics:
    """Stored statistics: ``intervals[column][(ds, inp, method)]`` and ``significance[(ds, inp)]``
    (``{"best", "second", "diff", "lo", "hi", "p_boot", "p_wilcoxon", "n_frames", "significant"}``;
    ``{"best", "second", "untested": True}`` with fewer than 2 common frames)."""

    intervals: Dict[str, Dict[Tuple[str, str, str], dict]] = field(default_factory=dict)
    significance: Dict[Tuple[str, str], dict] = field(default_factory=dict)
    n_boot: int = DEFAULT_BOOT
    seed: int = DEFAULT_SEED
    level: float = 0.95


def _significance(out: Path, meta: dict, pf, sm, n_boot, seed, level, pool=None,
                  cache: Optional[dict] = None) -> Dict[Tuple[str, str], dict]:
    res = {}
    ok = sm[(sm.n_frames > 0) & (sm.method != OPTIMAL)]
    for (ds, inp), g in ok.groupby(["dataset", "input"], sort=False):
        by = dict(zip(g.method, g.auc))
        order = method_order(meta, list(by))
        best, second = best_two({m: by[m] for m in order})
        if not best or not second:
            continue
        t = best_vs_runner_up(out, meta, pf, str(ds), str(inp), best, second, n_boot, seed, level, pool, cache)
        res[(str(ds), str(inp))] = {"best": best, "second": second, **(t or {"untested": True})}
    return res


def compute_statistics(out, n_boot: int = DEFAULT_BOOT, seed: int = DEFAULT_SEED, level: float = 0.95,
                       progress: bool = False, pool=None) -> Statistics:
    """Compute and store (statistics.json) the intervals of every AUC column Table II shows and the
    best-vs-runner-up test of every row of the primary criterion (``pool``: bin large entries'
    frames on a Dask cluster, :mod:`confbench.results.replicates`)."""
    from .csvread import read_results_csv

    out = Path(out)
    meta = read_run_json(out)
    pf = read_results_csv(out / "per_frame.csv")
    sm = read_results_csv(out / "summary.csv")
    st = Statistics(n_boot=n_boot, seed=seed, level=level)
    cache: dict = {}
    for col in ["auc"] + [f"auc_{c}" for c in extra_criteria(meta)]:
        st.intervals[col] = auc_intervals(out, meta, pf, sm, n_boot, seed, level, column=col, progress=progress,
                                          pool=pool, cache=cache)
    st.significance = _significance(out, meta, pf, sm, n_boot, seed, level, pool, cache)
    doc = {"format": STATISTICS_FORMAT, "summary_sha256": _summary_hash(out), "n_boot": n_boot, "seed": seed,
           "level": level,
           "intervals": {c: {"|".join(k): v for k, v in ivs.items()} for c, ivs in st.intervals.items()},
           "significance": {"|".join(k): v for k, v in st.significance.items()}}
    atomic_write_text(out / STATISTICS_FILE, json.dumps(doc, default=float, indent=1, sort_keys=True))
    return st


def read_statistics(out) -> Optional[Statistics]:
    """The stored statistics of a results folder, or None when it has none. Refused when
    summary.csv changed since they were computed (``confbench summarize RUN`` rebuilds them)."""
    out = Path(out)
    p = out / STATISTICS_FILE
    if not p.exists():
        return None
    try:
        doc = json.loads(p.read_text())
    except ValueError:
        raise ConfigError(f"{p} is not valid JSON; rebuild it with 'confbench summarize {out}'") from None
    if doc.get("format") != STATISTICS_FORMAT or doc.get("summary_sha256") != _summary_hash(out):
        raise ConfigError(f"{p} was computed from another summary.csv; rebuild it with 'confbench summarize {out}'")
    return Statistics(
        intervals={c: {tuple(k.split("|", 2)): v for k, v in ivs.items()} for c, ivs in doc["intervals"].items()},
        significance={tuple(k.split("|", 1)): v for k, v in doc["significance"].items()},
        n_boot=doc["n_boot"], seed=doc["seed"], level=doc["level"])
