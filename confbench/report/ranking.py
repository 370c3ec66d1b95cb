"""The order of methods within a (dataset, input) row of summary.csv: shared by the page and the
figures (which methods count as a row's best)."""
from __future__ import annotations

import math
from typing import List, Optional, Tuple

from ..results.folder import method_order

#: methods a row's maps and default ROC curves show (besides DDCV and the optimum)
N_BEST = 3


def _finite(x) -> bool:
    try:
        return x is not None and math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def groups(sm) -> List[Tuple[str, str, object]]:
    """``[(dataset, input, rows)]`` of the entries with frames, in the run's order."""
    ok = sm[sm.n_frames > 0]
    return [(str(ds), str(inp), g) for (ds, inp), g in ok.groupby(["dataset", "input"], sort=False)]


def ranked(meta: dict, g, col: str = "auc") -> List[str]:
    """The methods of one (dataset, input) from best (lowest AUC) to worst; missing values last."""
    by = {str(r.method): getattr(r, col) for r in g.itertuples() if r.method != "optimal"}
    order = method_order(meta, list(by))
    return sorted(order, key=lambda m: (not _finite(by[m]), float(by[m]) if _finite(by[m]) else 0.0))


def is_ddcv(meta: dict, label: str) -> bool:
    return (meta.get("methods", {}).get(label) or {}).get("name", label) == "ddcv"


def best_and_ddcv(meta: dict, g, n: int = N_BEST) -> List[str]:
    """A row's ``n`` best methods, then any DDCV method not among them."""
    order = ranked(meta, g)
    return order[:n] + [m for m in order[n:] if is_ddcv(meta, m)]


def task_of(meta: dict, rel: str) -> Optional[Tuple[str, str, str]]:
    """(dataset, input, frame) of a task folder's relative path (``maps/<rel>.npz``), or None."""
    for t in meta.get("manifest") or []:
        if t.get("dir") == rel:
            return str(t["dataset"]), str(t["input"]), str(t["frame"])
    return None


def map_methods(meta: dict, sm, rel: str) -> Optional[List[str]]:
    """The methods a saved frame's map figure shows: its row's best and DDCV (None: unknown row)."""
    w = task_of(meta, rel)
    if w is None:
        return None
    g = sm[(sm.dataset.astype(str) == w[0]) & (sm.input.astype(str) == w[1]) & (sm.n_frames > 0)]
    return best_and_ddcv(meta, g) if len(g) else None
