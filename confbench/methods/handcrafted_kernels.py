"""Numba kernels behind the windowed hand-crafted confidence measures.

These are the loops that have no cheap box-filter formulation (counting
agreeing neighbours, counting distinct values, windowed medians).  They work
on a square window of radius ``radius`` ((2r+1) x (2r+1) pixels) clipped to
the image: neighbours outside the image are simply not visited, and invalid
(non-finite) disparities are skipped.  Rows are processed in parallel.

They are private helpers of :mod:`confbench.methods.handcrafted`, which
validates the inputs and documents the measures; call those instead.
"""
from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(parallel=True, cache=True)
def agreement_counts(disp, radius, tol):
    """Per pixel: (#valid window pixels q != p with |d_q - d_p| <= tol, #valid q != p).

    Only computed at valid (finite) centres; invalid centres get (0, 0).
    Differences are taken in float64.
    """
    H, W = disp.shape
    agree = np.zeros((H, W), np.int32)
    nbrs = np.zeros((H, W), np.int32)
    for y in nb.prange(H):
        y0 = max(0, y - radius)
        y1 = min(H, y + radius + 1)
        for x in range(W):
            c = np.float64(disp[y, x])
            if not np.isfinite(c):
                continue
            x0 = max(0, x - radius)
            x1 = min(W, x + radius + 1)
            a = 0
            n = 0
            for yy in range(y0, y1):
                for xx in range(x0, x1):
                    v = np.float64(disp[yy, xx])
                    if np.isfinite(v):
                        n += 1
                        if abs(v - c) <= tol:
                            a += 1
            # the centre itself is valid and always agrees: leave it out
            agree[y, x] = a - 1
            nbrs[y, x] = n - 1
    return agree, nbrs


@nb.njit(parallel=True, cache=True)
def distinct_counts(labels, radius, nbins):
    """Per pixel: (#distinct labels among valid window pixels, #valid window pixels).

    ``labels`` is int32 (H, W) with values in [0, nbins) or -1 for invalid.
    A sliding histogram per row: each step adds the incoming column and
    removes the outgoing one, so the cost is O(H * W * (2r+1)).
    """
    H, W = labels.shape
    distinct = np.zeros((H, W), np.int32)
    count = np.zeros((H, W), np.int32)
    for y in nb.prange(H):
        y0 = max(0, y - radius)
        y1 = min(H, y + radius + 1)
        hist = np.zeros(nbins, np.int32)
        nd = 0
        nv = 0
        for xx in range(0, min(W, radius + 1)):
            for yy in range(y0, y1):
                lab = labels[yy, xx]
                if lab >= 0:
                    if hist[lab] == 0:
                        nd += 1
                    hist[lab] += 1
                    nv += 1
        for x in range(W):
            if x > 0:
                xin = x + radius
                if xin < W:
                    for yy in range(y0, y1):
                        lab = labels[yy, xin]
                        if lab >= 0:
                            if hist[lab] == 0:
                                nd += 1
                            hist[lab] += 1
                            nv += 1
                xout = x - radius - 1
                if xout >= 0:
                    for yy in range(y0, y1):
                        lab = labels[yy, xout]
                        if lab >= 0:
                            hist[lab] -= 1
                            if hist[lab] == 0:
                                nd -= 1
                            nv -= 1
            distinct[y, x] = nd
            count[y, x] = nv
    return distinct, count


@nb.njit(cache=True)
def _select(buf, n, k):
    """The k-th smallest of buf[:n] (0-based), partially reordering buf in place.

    Iterative quickselect with a median-of-three pivot (Hoare partition);
    afterwards buf[:k] <= buf[k] <= buf[k+1:n].
    """
    lo = 0
    hi = n - 1
    while hi > lo:
        mid = (lo + hi) // 2
        a = buf[lo]
        b = buf[mid]
        c = buf[hi]
        if a > b:
            a, b = b, a
        if b > c:
            b = c
            if a > b:
                b = a
        pivot = b
        i = lo
        j = hi
        while i <= j:
            while buf[i] < pivot:
                i += 1
            while buf[j] > pivot:
                j -= 1
            if i <= j:
                t = buf[i]
                buf[i] = buf[j]
                buf[j] = t
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            break
    return buf[k]


@nb.njit(parallel=True, cache=True)
def window_nanmedian(disp, radius):
    """Median of the valid disparities in each window, at valid centres (NaN elsewhere).

    An even number of values gives the mean of the two middle ones (the
    ``numpy.median`` convention), computed in float64.
    """
    H, W = disp.shape
    out = np.full((H, W), np.nan, np.float64)
    k = 2 * radius + 1
    for y in nb.prange(H):
        buf = np.empty(k * k, np.float64)
        y0 = max(0, y - radius)
        y1 = min(H, y + radius + 1)
        for x in range(W):
            if not np.isfinite(disp[y, x]):
                continue
            x0 = max(0, x - radius)
            x1 = min(W, x + radius + 1)
            n = 0
            for yy in range(y0, y1):
                for xx in range(x0, x1):
                    v = disp[yy, xx]
                    if np.isfinite(v):
                        buf[n] = v
                        n += 1
            h = n // 2
            hi = _select(buf, n, h)
            if n % 2 == 1:
                out[y, x] = hi
            else:
                # after the selection buf[:h] holds the h smallest values
                lo = buf[0]
                for i in range(1, h):
                    if buf[i] > lo:
                        lo = buf[i]
                out[y, x] = 0.5 * (lo + hi)
    return out
