"""Ranks of values with ties sharing their mean rank (``scipy.stats.rankdata``'s "average"
method) in NumPy: ``scipy.stats`` takes 1-2 s to import, paid by every worker process that
checks a prior's orientation."""
from __future__ import annotations

import numpy as np


def average_ranks(values) -> np.ndarray:
    """1-based float64 ranks of the flattened ``values`` (ascending); tied values get the mean of
    the ranks they span. NaN sorts last and ties with NaN, as in NumPy's sort."""
    a = np.asarray(values).ravel()
    order = np.argsort(a, kind="mergesort")
    s = a[order]
    starts = np.ones(a.size, bool)
    if a.size > 1:
        starts[1:] = (s[1:] != s[:-1]) & ~(np.isnan(s[1:]) & np.isnan(s[:-1])) if s.dtype.kind == "f" \
            else s[1:] != s[:-1]
    group = np.cumsum(starts) - 1
    bounds = np.append(np.flatnonzero(starts), a.size)  # group g spans sorted positions [b[g], b[g+1])
    mean_rank = 0.5 * (bounds[:-1] + 1 + bounds[1:])
    out = np.empty(a.size, np.float64)
    out[order] = mean_rank[group]
    return out
