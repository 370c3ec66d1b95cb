"""Brute-force references (no tests here) for the AD-Census matcher and the cost-curve measures.

Written from the definitions (docs/cost_measures.md, confbench.inputs.adcensus
docstring) with plain Python loops, independent of the numba kernels.
"""
import math

import numpy as np

INF = float("inf")


def grey(img):
    # the same ITU-R 601 weights OpenCV's RGB2GRAY uses, rounded like cv2 (checked against cv2 in a test)
    import cv2
    return cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY)


def census_bits(g, y, x, hw, hh):
    H, W = g.shape
    bits = []
    for dy in range(-hh, hh + 1):
        for dx in range(-hw, hw + 1):
            if dy == 0 and dx == 0:
                continue
            yy = min(max(y + dy, 0), H - 1)
            xx = min(max(x + dx, 0), W - 1)
            bits.append(1 if g[yy, xx] < g[y, x] else 0)
    return bits


def pixel_cost(L, R, gL, gR, y, xl, xr, hw=4, hh=3, lc=30.0, la=10.0):
    bl = census_bits(gL, y, xl, hw, hh)
    br = census_bits(gR, y, xr, hw, hh)
    ham = sum(a != b for a, b in zip(bl, br))
    ad = sum(abs(int(L[y, xl, c]) - int(R[y, xr, c])) for c in range(3)) / 3.0
    return (1 - math.exp(-ham / lc)) + (1 - math.exp(-ad / la))


def raw_volume(L, R, D, right_view=False, **kw):
    gL, gR = grey(L), grey(R)
    H, W = gL.shape
    out = np.full((D, H, W), INF)
    for d in range(D):
        for y in range(H):
            for x in range(W):
                if right_view:
                    if x + d < W:
                        out[d, y, x] = pixel_cost(L, R, gL, gR, y, x + d, x, **kw)
                elif x - d >= 0:
                    out[d, y, x] = pixel_cost(L, R, gL, gR, y, x, x - d, **kw)
    return out


def box_volume(raw, r):
    """Mean over the defined cells of each (2r+1)^2 window (undefined stays inf)."""
    D, H, W = raw.shape
    out = np.full_like(raw, INF)
    for d in range(D):
        for y in range(H):
            for x in range(W):
                if not np.isfinite(raw[d, y, x]):
                    continue
                vals = [raw[d, yy, xx] for yy in range(max(0, y - r), min(H, y + r + 1))
                        for xx in range(max(0, x - r), min(W, x + r + 1)) if np.isfinite(raw[d, yy, xx])]
                out[d, y, x] = sum(vals) / len(vals)
    return out


def sgm_volume(C, p1, p2, paths):
    """Mean over paths of L_r(p, d) = C(p, d) + min(L(p-r, d), L(p-r, d+-1) + P1, min L(p-r) + P2) - min L(p-r)."""
    D, H, W = C.shape
    dirs = [(0, 1), (0, -1), (1, 0), (-1, 0)]
    if paths == 8:
        dirs += [(1, 1), (1, -1), (-1, 1), (-1, -1)]
    total = np.zeros_like(C)
    for dy, dx in dirs:
        Lr = np.full_like(C, np.nan)
        ys = range(H) if dy >= 0 else range(H - 1, -1, -1)
        xs = list(range(W)) if dx >= 0 else list(range(W - 1, -1, -1))
        if dy == 0:
            order = [(y, x) for y in range(H) for x in xs]
        else:
            order = [(y, x) for y in ys for x in range(W)]
        for y, x in order:
            py, px = y - dy, x - dx
            if not (0 <= py < H and 0 <= px < W):
                Lr[:, y, x] = C[:, y, x]
                continue
            prev = Lr[:, py, px]
            assert not np.isnan(prev).any()
            m = prev.min()
            for d in range(D):
                cands = [prev[d], m + p2]
                if d > 0:
                    cands.append(prev[d - 1] + p1)
                if d + 1 < D:
                    cands.append(prev[d + 1] + p1)
                Lr[d, y, x] = C[d, y, x] + min(cands) - m
        total += Lr
    return total / len(dirs)


def wta(vol, subpixel=True):
    D, H, W = vol.shape
    out = np.full((H, W), np.nan)
    for y in range(H):
        for x in range(W):
            c = vol[:, y, x]
            fin = [d for d in range(D) if np.isfinite(c[d])]
            if not fin:
                continue
            m = min(c[d] for d in fin)
            d1 = min(d for d in fin if c[d] == m)
            r = float(d1)
            if subpixel and 0 < d1 < D - 1 and np.isfinite(c[d1 - 1]) and np.isfinite(c[d1 + 1]):
                den = c[d1 - 1] - 2 * c[d1] + c[d1 + 1]
                if den > 0:
                    r = d1 + min(0.5, max(-0.5, (c[d1 - 1] - c[d1 + 1]) / (2 * den)))
            out[y, x] = r if r > 0 else np.nan
    return out


# ------------------------------------------------------------------ curve statistics, from the definitions

def stats(curve):
    """dict(c1, d1, c2, d2, c2m, local) of one curve (list), per the documented conventions."""
    D = len(curve)
    fin = [d for d in range(D) if curve[d] < INF]
    if not fin:
        return None
    c1 = min(curve[d] for d in fin)
    d1 = min(d for d in fin if curve[d] == c1)
    others = [d for d in fin if d != d1]
    c2 = min(curve[d] for d in others) if others else None
    d2 = min(d for d in others if curve[d] == c2) if others else None
    local = []
    for d in fin:
        left = curve[d - 1] if d > 0 else INF
        right = curve[d + 1] if d + 1 < D else INF
        if curve[d] < left and curve[d] < right:
            local.append(d)
    lo = [d for d in local if d != d1]
    c2m = min(curve[d] for d in lo) if lo else max(curve[d] for d in fin)
    return dict(c1=c1, d1=d1, c2=c2, d2=d2, c2m=c2m, local=local, fin=fin,
                csum=sum(curve[d] for d in fin))


def neighbour_pair(curve, d1):
    D = len(curve)
    a = curve[d1 - 1] if d1 > 0 else INF
    b = curve[d1 + 1] if d1 + 1 < D else INF
    if a == INF:
        a = b
    if b == INF:
        b = a
    return (None, None) if a == INF else (a, b)
