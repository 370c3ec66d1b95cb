"""Bootstrap intervals and best-vs-runner-up tests for a saved results folder (cached).

:func:`auc_intervals` gives, per (dataset, input, method) of summary.csv, the bootstrap interval
of its AUC over frames (:mod:`confbench.metrics.stats`): per-image protocols from the per-frame
AUCs of per_frame.csv, pooled protocols by recomputing the pooled curve from the saved pixels
(:func:`confbench.run.results.iter_pixels`). :func:`best_vs_runner_up` compares the two lowest
AUCs of a (dataset, input) row on the same frames (paired bootstrap + Wilcoxon over per-frame
AUCs). Results are cached in ``<run>/intervals.json``, keyed on summary.csv's content and the
bootstrap settings, so tables are cheap to rewrite.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Dict, Optional, Tuple

import numpy as np

from ..atomic import atomic_write_text
from ..metrics.protocol import Protocol
from ..metrics.stats import DEFAULT_BOOT, DEFAULT_SEED, bootstrap_mean, bootstrap_pooled, paired_bootstrap, wilcoxon_p

OPTIMAL = "optimal"
CACHE = "intervals.json"


def _key(out: Path, n_boot: int, seed: int, level: float, column: str) -> str:
    h = hashlib.sha256((out / "summary.csv").read_bytes()).hexdigest()[:16]
    return f"{h}|{n_boot}|{seed}|{level}|{column}|v1"


def _frames(out: Path, ds: str, inp: str, meth: str):
    from ..run import iter_pixels

    return [(fid, (e, c, g)) for fid, e, c, g in iter_pixels(out, ds, inp, meth)]


def auc_intervals(out, meta: dict, pf, sm, n_boot: int = DEFAULT_BOOT, seed: int = DEFAULT_SEED,
                  level: float = 0.95, column: str = "auc", progress: bool = False) -> Dict[Tuple[str, str, str], dict]:
    """``{(dataset, input, method): {"est", "se", "lo", "hi", "n_boot", "n_frames"}}`` of ``column``
    (``auc`` or an extra criterion's ``auc_<name>``; pooled intervals exist for the primary
    criterion only). Entries with fewer than 2 frames have no interval (lo = hi = NaN)."""
    out = Path(out)
    protocol = Protocol.from_dict(meta["protocol"])
    key = _key(out, n_boot, seed, level, column)
    cache_path = out / CACHE
    cache = {}
    if cache_path.exists():
        try:
            cache = json.loads(cache_path.read_text())
        except ValueError:
            cache = {}
    if key in cache.get("auc", {}):
        return {tuple(k.split("|", 2)): v for k, v in cache["auc"][key].items()}
    res = {}
    rows = list(sm[sm.n_frames > 0].itertuples())
    it = rows
    if progress:
        from tqdm import tqdm

        it = tqdm(rows, desc="bootstrap intervals", unit="entry", leave=False)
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
            frames = [f for _, f in _frames(out, ds, inp, meth)]
            if len(frames) < 2:
                res[(ds, inp, meth)] = {"est": float(r.auc), "se": np.nan, "lo": np.nan, "hi": np.nan,
                                        "n_boot": 0, "n_frames": len(frames)}
                continue
            iv = bootstrap_pooled(frames, protocol, n_boot, seed, level)
        iv["n_frames"] = n
        res[(ds, inp, meth)] = iv
    cache.setdefault("auc", {})[key] = {"|".join(k): v for k, v in res.items()}
    try:
        atomic_write_text(cache_path, json.dumps(cache, default=float))
    except OSError:
        pass   # a read-only results folder: intervals are recomputed next time
    return res


def best_vs_runner_up(out, meta: dict, pf, ds: str, inp: str, best: str, second: str,
                      n_boot: int = DEFAULT_BOOT, seed: int = DEFAULT_SEED, level: float = 0.95) -> Optional[dict]:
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
        fa = dict(_frames(out, ds, inp, best))
        fb = dict(_frames(out, ds, inp, second))
        fr = [f for f in common if f in fa and f in fb]
        if len(fr) < 2:
            return None
        r = paired_bootstrap([fa[f] for f in fr], [fb[f] for f in fr], protocol, n_boot, seed, level)
    pw = wilcoxon_p(a[common].to_numpy(float), b[common].to_numpy(float))
    return {"diff": r["est"], "lo": r["lo"], "hi": r["hi"], "p_boot": r["p"], "p_wilcoxon": pw,
            "n_frames": len(common), "significant": bool(r["hi"] < 0 and np.isfinite(pw) and pw < 1 - level)}
