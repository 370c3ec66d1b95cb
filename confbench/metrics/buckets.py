"""Order-free bucket sums around sorted thresholds (exact ties): the kernel that every exact
prefix sum uses, per frame (:func:`confbench.metrics.roc.prefix_sums`) and pooled
(:func:`confbench.metrics.selection.pass_buckets`), so one compiled function serves both."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _bucket_w(conf, vals, w, u, cnt, sums):
    """Counts (weights ``w``; empty: 1 each) and float64 sums per bucket of the sorted thresholds
    ``u`` (buckets as in :func:`confbench.metrics.roc._bucket_pass`; order-free, so partial
    results add up). A branch-free count over few thresholds, a binary search over many."""
    m = u.shape[0]
    weighted = w.shape[0] > 0
    for j in range(conf.shape[0]):
        x = conf[j]
        if m <= 48:
            lo = 0
            for i in range(m):
                lo += u[i] < x
        else:
            a, b = 0, m
            while a < b:
                h = (a + b) >> 1
                if u[h] < x:
                    a = h + 1
                else:
                    b = h
            lo = a
        k = 2 * lo
        if lo < m:
            if u[lo] == x:
                k += 1
        cnt[k] += w[j] if weighted else 1
        for ch in range(vals.shape[0]):
            sums[ch, k] += vals[ch, j]


_NO_WEIGHTS = np.zeros(0, dtype=np.int64)


class _Buckets(NamedTuple):
    """Per-bucket counts and sums of an order-free pass (exact ties), as :class:`_TieSums` has."""

    cnt: np.ndarray
    sums: np.ndarray


