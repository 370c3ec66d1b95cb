"""Numba kernels behind the windowed hand-crafted confidence measures.

These are the loops that have no cheap box-filter formulation (counting
agreeing neighbours, counting distinct values, windowed medians).  They work
on a square window of radius ``radius`` ((2r+1) x (2r+1) pixels) clipped to
the image: neighbours outside the image are simply not visited, and invalid
(non-finite) disparities are skipped.

They are compiled serial (no ``parallel=True``) and release the GIL: the
runner parallelises over frames with worker processes, and a process that has
used numba's OpenMP threading layer cannot safely ``fork()`` (libgomp aborts
the child with "fork() called from a process already using GNU OpenMP").
Threads calling these kernels concurrently do run in parallel.

They are private helpers of :mod:`confbench.methods.handcrafted`, which
validates the inputs and documents the measures; call those instead.
"""
from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def agreement_counts(disp, radius, tol):
    """Per pixel: #valid window pixels q != p with |d_q - d_p| <= tol.

    Only computed at valid (finite) centres (0 elsewhere); NaN neighbours
    never agree (the comparison is False).  Differences in float64.  The
    number of valid neighbours comes from a box filter in the caller.
    """
    H, W = disp.shape
    agree = np.zeros((H, W), np.int32)
    for y in range(H):
        y0 = max(0, y - radius)
        y1 = min(H, y + radius + 1)
        for x in range(W):
            c = np.float64(disp[y, x])
            if not np.isfinite(c):
                continue
            x0 = max(0, x - radius)
            x1 = min(W, x + radius + 1)
            a = 0
            for yy in range(y0, y1):
                for xx in range(x0, x1):
                    if abs(np.float64(disp[yy, xx]) - c) <= tol:
                        a += 1
            agree[y, x] = a - 1  # the centre always agrees with itself: leave it out
    return agree


@nb.njit(cache=True, nogil=True)
def distinct_counts(labels, radius, nbins):
    """Per pixel: (#distinct labels among valid window pixels, #valid window pixels).

    ``labels`` is int32 (H, W) with values in [0, nbins) or -1 for invalid.
    A sliding histogram per row: each step adds the incoming column and
    removes the outgoing one, so the cost is O(H * W * (2r+1)).
    """
    H, W = labels.shape
    distinct = np.zeros((H, W), np.int32)
    count = np.zeros((H, W), np.int32)
    for y in range(H):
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


@nb.njit(cache=True, nogil=True)
def window_nanmedian(disp, radius):
    """Median of the valid disparities in each window, at valid centres (NaN elsewhere).

    An even number of values gives the mean of the two middle ones (the
    ``numpy.median`` convention), computed in float64.

    Per row, the window's valid values are kept sorted while it slides: the
    (2r+1)-pixel columns are sorted once (insertion sort), and each step
    merges the incoming column in and the outgoing column out in one linear
    pass, so a step costs O((2r+1)^2) without any per-pixel sort.
    """
    H, W = disp.shape
    out = np.full((H, W), np.nan, np.float64)
    k = 2 * radius + 1
    for y in range(H):
        y0 = max(0, y - radius)
        y1 = min(H, y + radius + 1)
        # sorted valid values of every column of the strip
        cols = np.empty((W, k), np.float64)
        cnt = np.zeros(W, np.int64)
        for x in range(W):
            m = 0
            for yy in range(y0, y1):
                v = np.float64(disp[yy, x])
                if np.isfinite(v):
                    i = m
                    while i > 0 and cols[x, i - 1] > v:
                        cols[x, i] = cols[x, i - 1]
                        i -= 1
                    cols[x, i] = v
                    m += 1
            cnt[x] = m
        a = np.empty(k * k, np.float64)  # the sorted window
        b = np.empty(k * k, np.float64)  # scratch for the next one
        n = 0
        for xx in range(0, min(W, radius + 1)):  # window of x = 0
            i = n - 1
            j = cnt[xx] - 1
            t = n + cnt[xx] - 1
            while j >= 0:  # merge from the back, in place
                if i >= 0 and a[i] > cols[xx, j]:
                    a[t] = a[i]
                    i -= 1
                else:
                    a[t] = cols[xx, j]
                    j -= 1
                t -= 1
            n += cnt[xx]
        for x in range(W):
            if x > 0:
                xin = x + radius
                xout = x - radius - 1
                na = cnt[xin] if xin < W else 0
                nr = cnt[xout] if xout >= 0 else 0
                if na > 0 or nr > 0:
                    i = 0
                    j = 0
                    q = 0
                    t = 0
                    while i < n:
                        v = a[i]
                        if q < nr and cols[xout, q] == v:  # drop one copy of an outgoing value
                            q += 1
                            i += 1
                            continue
                        while j < na and cols[xin, j] < v:
                            b[t] = cols[xin, j]
                            t += 1
                            j += 1
                        b[t] = v
                        t += 1
                        i += 1
                    while j < na:
                        b[t] = cols[xin, j]
                        t += 1
                        j += 1
                    a, b = b, a
                    n = t
            if np.isfinite(disp[y, x]):
                h = n // 2
                if n % 2 == 1:
                    out[y, x] = a[h]
                else:
                    out[y, x] = 0.5 * (a[h - 1] + a[h])
    return out
