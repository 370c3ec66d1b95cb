"""Numba kernels behind the cost-curve confidence measures.

Private helpers of :mod:`confbench.methods.cost_measures` (which validates
inputs and documents every measure; call that). Volumes are float32
(D, H, W), lower = better, +inf = undefined (see :class:`confbench.frame.Inputs`).
Kernels are serial and release the GIL (no OpenMP layer: the runner forks
worker processes). Every per-row loop runs over contiguous x with d outer,
so one pass streams the volume once.

Conventions (the same in the docs table, docs/cost_measures.md):

* c1, d1: the minimum finite cost and the smallest d attaining it.
* c2, d2: the **second minimum** -- the smallest cost over d != d1 (ties with
  c1 give c2 = c1); d2 the smallest such d.
* local minimum: a finite c(d) strictly below both neighbours, a neighbour
  outside 0..D-1 or undefined (+inf) counting as +inf.
* c2m, d2m: the **second local minimum** -- the smallest local minimum at
  d != d1. When the curve has none, c2m = the largest finite cost of the curve
  (so a single-valley curve scores as very distinctive, not as invalid) and d2m = -1.
"""
from __future__ import annotations

import numba as nb
import numpy as np

INF = np.float32(np.inf)


@nb.njit(cache=True, nogil=True)
def curve_stats(cv, y0, y1, want_local, c1, d1, c2, d2, c2m, d2m, csum, cmax, nfin, nloc):
    """Per pixel of rows y0:y1: c1, d1, c2, d2, sum/max/count of finite costs and
    (``want_local``) c2m, d2m and the number of local minima. See the module conventions.
    """
    D, H, W = cv.shape
    lv1 = np.empty(W, np.float32)
    li1 = np.empty(W, np.int32)
    lv2 = np.empty(W, np.float32)
    li2 = np.empty(W, np.int32)
    for y in range(y0, y1):
        a1 = c1[y]
        i1 = d1[y]
        a2 = c2[y]
        i2 = d2[y]
        s = csum[y]
        mx = cmax[y]
        n = nfin[y]
        nl = nloc[y]
        for x in range(W):
            a1[x] = INF
            a2[x] = INF
            i1[x] = -1
            i2[x] = -1
            s[x] = 0.0
            mx[x] = -INF
            n[x] = 0
            nl[x] = 0
            lv1[x] = INF
            lv2[x] = INF
            li1[x] = -1
            li2[x] = -1
        for d in range(D):
            for x in range(W):
                v = cv[d, y, x]
                if v < a1[x]:
                    a2[x] = a1[x]
                    i2[x] = i1[x]
                    a1[x] = v
                    i1[x] = d
                elif v < a2[x]:
                    a2[x] = v
                    i2[x] = d
                if v < INF:
                    s[x] += v
                    n[x] += 1
                    if v > mx[x]:
                        mx[x] = v
            if want_local:
                for x in range(W):
                    v = cv[d, y, x]
                    if not v < INF:
                        continue
                    left = cv[d - 1, y, x] if d > 0 else INF
                    right = cv[d + 1, y, x] if d + 1 < D else INF
                    if v < left and v < right:
                        nl[x] += 1
                        if v < lv1[x]:
                            lv2[x] = lv1[x]
                            li2[x] = li1[x]
                            lv1[x] = v
                            li1[x] = d
                        elif v < lv2[x]:
                            lv2[x] = v
                            li2[x] = d
        if want_local:
            b = c2m[y]
            bi = d2m[y]
            for x in range(W):
                if li1[x] >= 0 and li1[x] != i1[x]:
                    b[x] = lv1[x]
                    bi[x] = li1[x]
                elif li2[x] >= 0:
                    b[x] = lv2[x]
                    bi[x] = li2[x]
                else:
                    b[x] = mx[x]
                    bi[x] = -1


@nb.njit(cache=True, nogil=True)
def neighbours(cv, d1, y0, y1, lo, hi):
    """c(d1 - 1) and c(d1 + 1) per pixel; a neighbour outside 0..D-1 or +inf is
    replaced by the other one (NaN when both are missing or d1 < 0)."""
    D, H, W = cv.shape
    for y in range(y0, y1):
        for x in range(W):
            k = d1[y, x]
            if k < 0:
                lo[y, x] = np.nan
                hi[y, x] = np.nan
                continue
            a = cv[k - 1, y, x] if k > 0 else INF
            b = cv[k + 1, y, x] if k + 1 < D else INF
            if not a < INF:
                a = b
            if not b < INF:
                b = a
            if not a < INF:
                lo[y, x] = np.nan
                hi[y, x] = np.nan
            else:
                lo[y, x] = a
                hi[y, x] = b


@nb.njit(cache=True, nogil=True)
def exp_sums(cv, c1, d1, mode, scale, y0, y1, out):
    """Per pixel sums over the finite costs of the curve (c1: the minimum):

    mode 0 (MLM): sum_d exp(-(c_d - c1) * scale)
    mode 1 (AML): sum_d exp(-(c_d - c1)^2 * scale)
    mode 2 (PER): sum_{d != d1} exp(-(c_d - c1)^2 * scale)
    mode 3 (NEM): sum_d p_d log p_d with p = softmax(-(c - c1) * scale)  (two sums)
    Terms in float32 (each in [0, 1]; an undefined cost gives exp(-inf) = 0),
    sums in float64. Pixels with d1 < 0 get NaN.
    """
    D, H, W = cv.shape
    acc = np.empty(W, np.float64)
    acc2 = np.empty(W, np.float64)
    sc = np.float32(scale)
    for y in range(y0, y1):
        for x in range(W):
            acc[x] = 0.0
            acc2[x] = 0.0
        m = c1[y]
        for d in range(D):
            row = cv[d, y]
            if mode == 0:
                for x in range(W):
                    acc[x] += np.exp(-(row[x] - m[x]) * sc)
            elif mode == 1:
                for x in range(W):
                    t = row[x] - m[x]
                    acc[x] += np.exp(-(t * t) * sc)
            elif mode == 2:
                for x in range(W):
                    t = row[x] - m[x]
                    if d != d1[y, x]:
                        acc[x] += np.exp(-(t * t) * sc)
            else:
                for x in range(W):
                    z = -(row[x] - m[x]) * sc
                    if z > -INF:
                        e = np.exp(z)
                        acc[x] += e
                        acc2[x] += e * z
        for x in range(W):
            if d1[y, x] < 0:
                out[y, x] = np.nan
            elif mode == 3:
                # sum p log p = sum e z / Z - log Z
                out[y, x] = acc2[x] / acc[x] - np.log(acc[x])
            else:
                out[y, x] = acc[x]


@nb.njit(cache=True, nogil=True)
def uniqueness(d1, c1, mode, out):
    """Binary measures from the WTA of one volume, per row.

    Left pixel x matches right pixel x - d1(x); the pixels sharing a right
    pixel are its competitors. mode 0 (UC): 1 for the competitor of lowest c1
    (ties: the leftmost), 0 for the others. mode 1 (ACC): 1 only for the
    competitor with the largest disparity and only if its c1 is strictly lower
    than every other competitor's. A pixel without competitors gets 1;
    d1 < 0 gives NaN.
    """
    H, W = d1.shape
    best_c = np.empty(W, np.float32)
    best_x = np.empty(W, np.int64)
    max_d = np.empty(W, np.int64)
    max_x = np.empty(W, np.int64)
    min_other = np.empty(W, np.float32)
    for y in range(H):
        for r in range(W):
            best_c[r] = INF
            best_x[r] = -1
            max_d[r] = -1
            max_x[r] = -1
        for x in range(W):
            k = d1[y, x]
            out[y, x] = np.nan if k < 0 else 0.0
            if k < 0:
                continue
            r = x - k
            if r < 0:
                continue
            c = c1[y, x]
            if best_x[r] < 0 or c < best_c[r]:
                best_c[r] = c
                best_x[r] = x
            if k > max_d[r]:
                max_d[r] = k
                max_x[r] = x
        if mode == 0:
            for r in range(W):
                if best_x[r] >= 0:
                    out[y, best_x[r]] = 1.0
        else:
            for r in range(W):
                min_other[r] = INF
            for x in range(W):
                k = d1[y, x]
                if k < 0 or x - k < 0:
                    continue
                r = x - k
                if x != max_x[r] and c1[y, x] < min_other[r]:
                    min_other[r] = c1[y, x]
            for r in range(W):
                x = max_x[r]
                if x >= 0 and c1[y, x] < min_other[r]:
                    out[y, x] = 1.0


@nb.njit(cache=True, nogil=True)
def right_min_at_match(rcv, d1, out):
    """min_d rcv[d, y, x - d1(y, x)]: the right view's best cost at the matched
    right pixel (NaN when d1 < 0 or x - d1 < 0)."""
    D, H, W = rcv.shape
    for y in range(H):
        for x in range(W):
            k = d1[y, x]
            r = x - k
            if k < 0 or r < 0:
                out[y, x] = np.nan
                continue
            m = INF
            for d in range(D):
                v = rcv[d, y, r]
                if v < m:
                    m = v
            out[y, x] = m if m < INF else np.nan


@nb.njit(cache=True, nogil=True)
def samm(cv, llp, lln, d1, out):
    """Self-aware matching measure: Pearson correlation of the left-right curve
    c(d) with the left-left curve s(d - d1) over the d where both are finite.

    llp[t, y, x] = self cost at offset +t (left x vs left x - t), lln[t, y, x]
    at offset -t (left x vs left x + t), t = 0..T. Fewer than 2 samples -> NaN;
    a constant curve -> 0. One pass per row (d outer, x inner), float64 sums,
    the correlation from the raw moments.
    """
    D, H, W = cv.shape
    T = llp.shape[0] - 1
    n = np.empty(W, np.float64)
    sa = np.empty(W, np.float64)
    sb = np.empty(W, np.float64)
    saa = np.empty(W, np.float64)
    sbb = np.empty(W, np.float64)
    sab = np.empty(W, np.float64)
    for y in range(H):
        for x in range(W):
            n[x] = 0.0
            sa[x] = 0.0
            sb[x] = 0.0
            saa[x] = 0.0
            sbb[x] = 0.0
            sab[x] = 0.0
        for d in range(D):
            for x in range(W):
                k = d1[y, x]
                if k < 0:
                    continue
                t = d - k
                if t > T or t < -T:
                    continue
                a = np.float64(cv[d, y, x])
                b = np.float64(llp[t, y, x] if t >= 0 else lln[-t, y, x])
                if a < np.inf and b < np.inf:
                    n[x] += 1.0
                    sa[x] += a
                    sb[x] += b
                    saa[x] += a * a
                    sbb[x] += b * b
                    sab[x] += a * b
        for x in range(W):
            if d1[y, x] < 0 or n[x] < 2:
                out[y, x] = np.nan
                continue
            cab = n[x] * sab[x] - sa[x] * sb[x]
            caa = n[x] * saa[x] - sa[x] * sa[x]
            cbb = n[x] * sbb[x] - sb[x] * sb[x]
            # a (numerically) constant curve has no shape to correlate: 0
            if caa <= 1e-9 * n[x] * saa[x] or cbb <= 1e-9 * n[x] * sbb[x]:
                out[y, x] = 0.0
                continue
            den = np.sqrt(caa * cbb)
            out[y, x] = cab / den if den > 0 else 0.0


@nb.njit(cache=True, nogil=True)
def zsad(gl, gr, disp, radius, y0, y1, out):
    """Rows y0:y1: mean zero-mean absolute difference of the (2r+1)^2 windows at left (y, x) and
    right (y, x - d), d = round(disparity) (grey levels, float64). The window is clipped to the
    cells where both the left and the right pixel are inside the image; the means are over that
    same clipped window. Invalid (NaN) disparity or x - d < 0 -> NaN. Each pixel is computed on
    its own, so row bands on threads give the same values."""
    H, W = gl.shape
    for y in range(y0, y1):
        ya = max(0, y - radius)
        yb = min(H, y + radius + 1)
        for x in range(W):
            dv = disp[y, x]
            if not np.isfinite(dv):
                out[y, x] = np.nan
                continue
            d = int(np.floor(dv + 0.5))
            if x - d < 0 or x - d >= W:
                out[y, x] = np.nan
                continue
            xa = max(x - radius, d, 0)
            xb = min(x + radius + 1, W, W + d)
            n = (yb - ya) * (xb - xa)
            sl = 0.0
            sr = 0.0
            for yy in range(ya, yb):
                for xx in range(xa, xb):
                    sl += gl[yy, xx]
                    sr += gr[yy, xx - d]
            ml = sl / n
            mr = sr / n
            s = 0.0
            for yy in range(ya, yb):
                for xx in range(xa, xb):
                    s += abs((gl[yy, xx] - ml) - (gr[yy, xx - d] - mr))
            out[y, x] = s / n
