"""Numba kernels of the AD-Census matcher (:mod:`confbench.inputs.adcensus`).

Layout everywhere: cost volumes are float32 ``(D, H, W)`` with
``vol[d, y, x]`` = cost of left (y, x) vs right (y, x - d) (left view) or of
right (y, x) vs left (y, x + d) (right view); +inf where the partner pixel
leaves the image. Lower = better.

The kernels are serial and release the GIL (``nogil=True``): the caller
splits work into row bands / disparity slices / SGM paths and runs them on a
thread pool, so no OpenMP threading layer is ever started (a process that has
used numba's OpenMP layer cannot safely ``fork()``, and the runner forks
worker processes). Private helpers: call :func:`confbench.inputs.adcensus.compute_adcensus`.
"""
from __future__ import annotations

import numba as nb
import numpy as np

INF = np.float32(np.inf)


@nb.njit(cache=True, nogil=True)
def popcount64(v):
    """Number of set bits of a uint64 (SWAR bit count)."""
    v = v - ((v >> np.uint64(1)) & np.uint64(0x5555555555555555))
    v = (v & np.uint64(0x3333333333333333)) + ((v >> np.uint64(2)) & np.uint64(0x3333333333333333))
    v = (v + (v >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return np.int64((v * np.uint64(0x0101010101010101)) >> np.uint64(56))


@nb.njit(cache=True, nogil=True)
def census(gray, half_w, half_h):
    """Census transform: bit k set where neighbour k is darker than the centre.

    Window (2*half_w+1) wide x (2*half_h+1) high, centre excluded, visited row
    by row (at most 63 bits). Neighbours outside the image take the nearest
    border pixel (replicate border).
    """
    H, W = gray.shape
    out = np.zeros((H, W), np.uint64)
    for y in range(H):
        for x in range(W):
            c = gray[y, x]
            code = np.uint64(0)
            for dy in range(-half_h, half_h + 1):
                yy = min(max(y + dy, 0), H - 1)
                for dx in range(-half_w, half_w + 1):
                    if dy == 0 and dx == 0:
                        continue
                    xx = min(max(x + dx, 0), W - 1)
                    code = code << np.uint64(1)
                    if gray[yy, xx] < c:
                        code = code | np.uint64(1)
            out[y, x] = code
    return out


@nb.njit(cache=True, nogil=True)
def raw_costs(left, right, cl, cr, lut_ham, lut_ad, out, y0, y1, right_view):
    """Per-pixel AD-Census costs for rows ``y0:y1`` into ``out`` (D, H, W).

    ``left``/``right``: uint8 (H, W, 3); ``cl``/``cr``: census codes.
    cost = lut_ham[hamming] + lut_ad[sum over channels of |L - R|].
    ``right_view``: fill the right-view volume (right x vs left x + d).
    """
    D, H, W = out.shape
    for y in range(y0, y1):
        for d in range(D):
            if right_view:
                lo, hi, sl, sr = 0, W - d, d, 0      # right x matches left x + d
            else:
                lo, hi, sl, sr = d, W, 0, -d         # left x matches right x - d
            for x in range(0, lo):
                out[d, y, x] = INF
            for x in range(hi, W):
                out[d, y, x] = INF
            for x in range(lo, hi):
                xl = x + sl
                xr = x + sr
                a0 = np.int32(left[y, xl, 0]) - np.int32(right[y, xr, 0])
                a1 = np.int32(left[y, xl, 1]) - np.int32(right[y, xr, 1])
                a2 = np.int32(left[y, xl, 2]) - np.int32(right[y, xr, 2])
                s = abs(a0) + abs(a1) + abs(a2)
                h = popcount64(cl[y, xl] ^ cr[y, xr])
                out[d, y, x] = lut_ham[h] + lut_ad[s]


#: fast-math flags that keep +inf semantics (no "ninf"): costs are finite or +inf, never NaN
_FM = {"nnan", "nsz", "reassoc", "contract"}


@nb.njit(cache=True, nogil=True, fastmath=_FM, inline="always")
def _min_padded(prev, D):
    """min of prev[1 : D + 1] in 8 independent chains (one serial chain of D dependent minima
    was most of a horizontal SGM step; a minimum is exact, so the order cannot change it)."""
    m0 = m1 = m2 = m3 = m4 = m5 = m6 = m7 = INF
    n8 = D - D % 8
    for d in range(1, n8 + 1, 8):
        m0 = min(m0, prev[d])
        m1 = min(m1, prev[d + 1])
        m2 = min(m2, prev[d + 2])
        m3 = min(m3, prev[d + 3])
        m4 = min(m4, prev[d + 4])
        m5 = min(m5, prev[d + 5])
        m6 = min(m6, prev[d + 6])
        m7 = min(m7, prev[d + 7])
    for d in range(n8 + 1, D + 1):
        m0 = min(m0, prev[d])
    return min(min(min(m0, m1), min(m2, m3)), min(min(m4, m5), min(m6, m7)))


@nb.njit(cache=True, nogil=True, fastmath=_FM)
def _sgm_step(prev, cur, cost, P1, P2):
    """One SGM recurrence on padded buffers (index 0 and D+1 hold +inf guards).

    cur[d] = cost[d] + min(prev[d], prev[d-1] + P1, prev[d+1] + P1, m + P2) - m,
    m = min over d of prev[d].
    """
    D = cost.shape[0]
    m = _min_padded(prev, D)
    mp2 = m + P2
    for d in range(1, D + 1):
        b = min(prev[d], min(prev[d - 1], prev[d + 1]) + P1)
        cur[d] = cost[d - 1] + min(b, mp2) - m


@nb.njit(cache=True, nogil=True, fastmath=_FM)
def sgm_horizontal_row(ct, acc, P1, P2, scale, prev, cur):
    """One row of :func:`sgm_horizontal` in the (W, D) layout: ``acc[x] = scale * (L_left->right(x) +
    L_right->left(x))`` from the row's costs ``ct[x]`` (both float32 (W, D), disparities contiguous).
    ``prev`` / ``cur``: float32 (D + 2,) scratch whose ends hold +inf (the step's guards)."""
    W, D = ct.shape
    for d in range(D):
        prev[d + 1] = ct[0, d]
        acc[0, d] = ct[0, d]
    for x in range(1, W):
        _sgm_step(prev, cur, ct[x], P1, P2)
        for d in range(D):
            acc[x, d] = cur[d + 1]
            prev[d + 1] = cur[d + 1]
    for d in range(D):
        prev[d + 1] = ct[W - 1, d]
        acc[W - 1, d] += ct[W - 1, d]
    for x in range(W - 2, -1, -1):
        _sgm_step(prev, cur, ct[x], P1, P2)
        for d in range(D):
            acc[x, d] += cur[d + 1]
            prev[d + 1] = cur[d + 1]
    for x in range(W):
        for d in range(D):
            acc[x, d] = acc[x, d] * scale


@nb.njit(cache=True, nogil=True, fastmath=_FM)
def sgm_horizontal(C, S, P1, P2, scale, y0, y1):
    """Rows y0:y1: S = scale * (L_left->right + L_right->left).

    Per row the (D, W) slab is transposed to (W, D) so the recurrence along x
    runs over contiguous disparities (:func:`sgm_horizontal_row`), and back. The matcher
    transposes with OpenCV instead (``adcensus._horizontal``, bitwise this kernel).
    """
    D, H, W = C.shape
    ct = np.empty((W, D), np.float32)
    acc = np.empty((W, D), np.float32)
    prev = np.full(D + 2, INF, np.float32)
    cur = np.full(D + 2, INF, np.float32)
    for y in range(y0, y1):
        for d in range(D):
            for x in range(W):
                ct[x, d] = C[d, y, x]
        sgm_horizontal_row(ct, acc, P1, P2, scale, prev, cur)
        for d in range(D):
            for x in range(W):
                S[d, y, x] = acc[x, d]


@nb.njit(cache=True, nogil=True, fastmath=_FM)
def sgm_vertical(C, S, P1, P2, dy, diagonals, scale):
    """S += scale * (sum of the paths arriving from row y - dy).

    Paths: from (y - dy, x - dx) for dx = 0 and, with ``diagonals``, dx = +1
    and -1; dy = +1 sweeps the rows top to bottom, -1 bottom to top. A pixel
    whose previous pixel is outside the image starts the path (L = C). Works
    in the (D, W) row layout: every inner loop runs over contiguous x.
    """
    D, H, W = C.shape
    inf = INF
    npath = 3 if diagonals else 1
    prev = np.empty((npath, D, W), np.float32)
    cur = np.empty((npath, D, W), np.float32)
    m = np.empty(W, np.float32)
    y = 0 if dy > 0 else H - 1
    for k in range(npath):
        for d in range(D):
            for x in range(W):
                prev[k, d, x] = C[d, y, x]
    for d in range(D):
        for x in range(W):
            S[d, y, x] += C[d, y, x] * (scale * npath)
    y += dy
    while 0 <= y < H:
        for k in range(npath):
            dx = 0 if k == 0 else (1 if k == 1 else -1)
            xa = max(0, dx)
            xb = W + min(0, dx)
            for x in range(W):
                m[x] = inf
            for d in range(D):
                for x in range(W):
                    m[x] = min(m[x], prev[k, d, x])
            for d in range(D):
                for x in range(0, xa):
                    cur[k, d, x] = C[d, y, x]
                for x in range(xb, W):
                    cur[k, d, x] = C[d, y, x]
                dm = d - 1 if d > 0 else d
                dp = d + 1 if d + 1 < D else d
                for x in range(xa, xb):
                    xp = x - dx
                    mp = m[xp]
                    b = min(prev[k, d, xp], min(prev[k, dm, xp], prev[k, dp, xp]) + P1)
                    cur[k, d, x] = C[d, y, x] + min(b, mp + P2) - mp
        for d in range(D):
            for x in range(W):
                t = cur[0, d, x]
                for k in range(1, npath):
                    t += cur[k, d, x]
                S[d, y, x] += t * scale
        prev, cur = cur, prev
        y += dy


@nb.njit(cache=True, nogil=True)
def left_to_right_volume(src, dst, d0, d1):
    """dst[d, y, x] = src[d, y, x + d] (left-view volume -> right-view volume); +inf where x + d >= W."""
    D, H, W = src.shape
    for d in range(d0, d1):
        for y in range(H):
            for x in range(W):
                if x + d < W:
                    dst[d, y, x] = src[d, y, x + d]
                else:
                    dst[d, y, x] = INF


@nb.njit(cache=True, nogil=True)
def wta_subpixel(vol, y0, y1, subpixel, out):
    """Winner-take-all disparity of rows y0:y1 with optional parabola refinement.

    d1 = the smallest d of minimal finite cost. Refinement: with both
    neighbours finite and curvature c(d1-1) - 2 c(d1) + c(d1+1) > 0, the
    vertex offset (c(d1-1) - c(d1+1)) / (2 * curvature), clipped to
    [-0.5, 0.5]. A pixel with no finite cost or a result <= 0 gets NaN.
    """
    D, H, W = vol.shape
    best = np.empty(W, np.float32)
    arg = np.empty(W, np.int64)
    for y in range(y0, y1):
        for x in range(W):
            best[x] = INF
            arg[x] = -1
        for d in range(D):
            for x in range(W):
                v = vol[d, y, x]
                if v < best[x]:
                    best[x] = v
                    arg[x] = d
        for x in range(W):
            d1 = arg[x]
            if d1 < 0:
                out[y, x] = np.nan
                continue
            r = np.float32(d1)
            if subpixel and d1 > 0 and d1 + 1 < D:
                cm = vol[d1 - 1, y, x]
                cp = vol[d1 + 1, y, x]
                if np.isfinite(cm) and np.isfinite(cp):
                    den = cm - 2.0 * best[x] + cp
                    if den > 0:
                        off = (cm - cp) / (2.0 * den)
                        off = min(0.5, max(-0.5, off))
                        r = np.float32(d1 + off)
            out[y, x] = r if r > 0 else np.nan


@nb.njit(cache=True, nogil=True)
def sgm_vertical_fused(C, S, P1, P2, dy, diagonals, scale):
    """The same as :func:`sgm_vertical` (bitwise: the same operations per element, the same
    order of the path sum), in one loop over (d, x) per row for all its paths: C and S are
    touched once per row instead of once per path, and each path's minimum over d is kept
    while its row is computed (no separate pass over the previous row). One band covering the
    whole image of :func:`sgm_vertical_band` (no cut edge, every row in one call)."""
    D, H, W = C.shape
    npath = 3 if diagonals else 1
    state = np.empty((npath, D, W), np.float32)
    state_m = np.empty((npath, W), np.float32)
    sgm_vertical_band(C, S, P1, P2, dy, diagonals, scale, 0, W, 0, W, 0 if dy > 0 else H - 1, H, True,
                      state, state_m)


@nb.njit(cache=True, nogil=True, fastmath=_FM, inline="always")
def _vert3_edges(c, p0, p0m, p0p, m0, p1, p1m, p1p, m1, p2, p2m, p2p, m2, q0, q1, q2, n0, n1, n2,
                 P1, P2, scale, W):
    """Columns 0 and W-1 of one (d, row) of :func:`sgm_vertical_band` with three paths."""
    for x in (0, W - 1):
        mp = m0[x]
        b = min(p0[x], min(p0m[x], p0p[x]) + P1)
        v0 = c[x] + min(b, mp + P2) - mp
        if x >= 1:
            mp = m1[x - 1]
            b = min(p1[x - 1], min(p1m[x - 1], p1p[x - 1]) + P1)
            v1 = c[x] + min(b, mp + P2) - mp
        else:
            v1 = c[x]
        if x + 1 < W:
            mp = m2[x + 1]
            b = min(p2[x + 1], min(p2m[x + 1], p2p[x + 1]) + P1)
            v2 = c[x] + min(b, mp + P2) - mp
        else:
            v2 = c[x]
        q0[x] = v0
        q1[x] = v1
        q2[x] = v2
        n0[x] = min(n0[x], v0)
        n1[x] = min(n1[x], v1)
        n2[x] = min(n2[x], v2)


@nb.njit(cache=True, nogil=True)
def census_padded(pad, half_w, half_h, y0, y1, out):
    """Rows y0:y1 of :func:`census` (bitwise) from ``pad``, the grey image with a replicate border
    of half_h rows / half_w columns (``cv2.BORDER_REPLICATE``): neighbour by neighbour over
    contiguous x, so the loop vectorises."""
    H, W = out.shape
    one, zero = np.uint64(1), np.uint64(0)
    for y in range(y0, y1):
        o = out[y]
        cen = pad[y + half_h]
        for x in range(W):
            o[x] = zero
        for dy in range(-half_h, half_h + 1):
            row = pad[y + half_h + dy]
            for dx in range(-half_w, half_w + 1):
                if dy == 0 and dx == 0:
                    continue
                for x in range(W):
                    o[x] = (o[x] << one) | (one if row[x + half_w + dx] < cen[x + half_w] else zero)



#: columns of the combined table of :func:`raw_costs_table` (>= 3 * 255 + 1)
AD_COLUMNS = 768


@nb.njit(cache=True, nogil=True)
def raw_costs_table(lp, rp, cl, cr, lut2, out, y0, y1, right_view):
    """:func:`raw_costs` (bitwise) for rows y0:y1, faster: planar int32 (3, H, W) channels
    ``lp`` / ``rp`` and one combined table ``lut2[h * AD_COLUMNS + s] = lut_ham[h] + lut_ad[s]``
    (the same float32 sum). Per (row, d) a vectorised loop computes the table indices
    (popcount, absolute differences), then a scalar loop looks them up."""
    D, H, W = out.shape
    ix = np.empty(W, np.int32)
    for y in range(y0, y1):
        l0, l1, l2, r0, r1, r2 = lp[0, y], lp[1, y], lp[2, y], rp[0, y], rp[1, y], rp[2, y]
        cly, cry = cl[y], cr[y]
        for d in range(D):
            o = out[d, y]
            n = max(W - d, 0)
            for j in range(n):  # left x = j + d vs right x = j
                x = j + d
                ix[j] = (np.int32(popcount64(cly[x] ^ cry[j])) * AD_COLUMNS + abs(l0[x] - r0[j])
                         + abs(l1[x] - r1[j]) + abs(l2[x] - r2[j]))
            off = 0 if right_view else d     # right view: right x = j matches left j + d
            for x in range(0, W - n):
                o[x if not right_view else n + x] = INF
            for j in range(n):
                o[j + off] = lut2[ix[j]]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def divide_by_counts(s, ry, cx, out):
    """out[y, x] = s[y, x] / (ry[y] * cx[x]) in float32 (the box mean's window sums over its clipped
    cell counts: the float32 product, then the division, as numpy's ``s / (ry[:, None] * cx)``).
    ``error_model="numpy"``: no division-by-zero check (the counts are >= 1), so the loop vectorises."""
    H, w = s.shape
    for y in range(H):
        r, so, oo = ry[y], s[y], out[y]
        for x in range(w):
            oo[x] = so[x] / (r * cx[x])



@nb.njit(cache=True, nogil=True, fastmath=_FM)
def sgm_vertical_band(C, S, P1, P2, dy, diagonals, scale, e0, e1, o0, o1, y, nrows, first, state, state_m):
    """Rows ``y, y + dy, ...`` (``nrows`` of them) of the vertical + diagonal SGM sweep on the columns
    ``e0:e1`` of the image only, adding to ``S`` at the columns ``o0:o1`` (e0 <= o0 <= o1 <= e1).

    ``state`` (npath, D, e1 - e0) and ``state_m`` (npath, e1 - e0), read and written in place:
    the path costs of the row before ``y`` on the band's columns and their minimum over d.
    ``first``: row ``y`` starts the sweep (state = C there, S += C * scale * npath), then the
    ``nrows - 1`` rows after it. The band's edge columns are treated as the image's (a diagonal
    path starts there), so where the band is cut from the image the values within ``r`` columns
    of the cut are not the whole image's after ``r`` rows: the caller keeps ``o0 - e0`` and
    ``e1 - o1`` >= the rows between two refreshes of those columns from the band that owns them.
    The same operations per element as :func:`sgm_vertical` (bitwise). The working rows
    are this kernel's own arrays and each loop runs over slices from 0 (LLVM does not vectorise
    the loops otherwise: a 1.5x slower kernel)."""
    D = C.shape[0]
    W = e1 - e0
    npath = 3 if diagonals else 1
    prev = np.empty((npath, D, W), np.float32)
    cur = np.empty((npath, D, W), np.float32)
    m = np.empty((npath, W), np.float32)
    mn = np.empty((npath, W), np.float32)
    a, b_ = o0 - e0, o1 - e0
    if first:
        for k in range(npath):
            for x in range(W):
                m[k, x] = INF
            for d in range(D):
                c = C[d, y, e0:e1]
                for x in range(W):
                    v = c[x]
                    prev[k, d, x] = v
                    m[k, x] = min(m[k, x], v)
        for d in range(D):
            c = C[d, y, e0:e1]
            s = S[d, y, e0:e1]
            sa, ca = s[a:b_], c[a:b_]
            for x in range(b_ - a):
                sa[x] += ca[x] * (scale * npath)
        y += dy
        nrows -= 1
    else:
        prev[...] = state
        m[...] = state_m
    for _ in range(nrows):
        for k in range(npath):
            for x in range(W):
                mn[k, x] = INF
        for d in range(D):
            dm = d - 1 if d > 0 else d
            dp = d + 1 if d + 1 < D else d
            c = C[d, y, e0:e1]
            s = S[d, y, e0:e1]
            p0, p0m, p0p, q0, m0, n0 = prev[0, d], prev[0, dm], prev[0, dp], cur[0, d], m[0], mn[0]
            if npath == 1:
                for x in range(W):
                    mp = m0[x]
                    b = min(p0[x], min(p0m[x], p0p[x]) + P1)
                    v = c[x] + min(b, mp + P2) - mp
                    q0[x] = v
                    n0[x] = min(n0[x], v)
                sa, r0 = s[a:b_], q0[a:b_]
                for x in range(b_ - a):
                    sa[x] += r0[x] * scale
                continue
            p1, p1m, p1p, q1, m1, n1 = prev[1, d], prev[1, dm], prev[1, dp], cur[1, d], m[1], mn[1]
            p2, p2m, p2p, q2, m2, n2 = prev[2, d], prev[2, dm], prev[2, dp], cur[2, d], m[2], mn[2]
            _vert3_edges(c, p0, p0m, p0p, m0, p1, p1m, p1p, m1, p2, p2m, p2p, m2, q0, q1, q2, n0, n1, n2,
                         P1, P2, scale, W)
            for x in range(1, W - 1):
                mp = m0[x]
                b = min(p0[x], min(p0m[x], p0p[x]) + P1)
                v0 = c[x] + min(b, mp + P2) - mp
                mp = m1[x - 1]
                b = min(p1[x - 1], min(p1m[x - 1], p1p[x - 1]) + P1)
                v1 = c[x] + min(b, mp + P2) - mp
                mp = m2[x + 1]
                b = min(p2[x + 1], min(p2m[x + 1], p2p[x + 1]) + P1)
                v2 = c[x] + min(b, mp + P2) - mp
                q0[x] = v0
                q1[x] = v1
                q2[x] = v2
                n0[x] = min(n0[x], v0)
                n1[x] = min(n1[x], v1)
                n2[x] = min(n2[x], v2)
            sa, r0, r1, r2 = s[a:b_], q0[a:b_], q1[a:b_], q2[a:b_]
            for x in range(b_ - a):
                t = r0[x]
                t += r1[x]
                t += r2[x]
                sa[x] += t * scale
        prev, cur = cur, prev
        m, mn = mn, m
        y += dy
    state[...] = prev
    state_m[...] = m

