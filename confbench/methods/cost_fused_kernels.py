"""Numba kernel of the fused cost-curve pass (:mod:`confbench.methods.cost_fused`).

One call visits rows y0:y1 of a float32 (D, H, W) volume and computes, per pixel, every
statistic the cost-curve measures read (:mod:`confbench.methods.cost_measures`): the row's
(D, W) slab is read from memory once (first loop over d: minimum, second minimum, finite
sum / max / count and the local minima), then re-read from cache for what needs c1 / d1
(the neighbours of d1 and the softmax-style sums). Serial, ``nogil``: the caller runs row
bands on a thread pool (no OpenMP layer, as everywhere in confbench: the runner forks).

Equality with the per-measure reference kernels (:mod:`confbench.methods.cost_measures_kernels`,
kept for the tests): every statistic except the exponential sums is **bitwise** equal (the same
comparisons in the same order of d, so NaN costs and ties behave exactly as there). The exponential sums use :func:`exp_neg`, a vectorisable float32
exp (Cody-Waite reduction + the Cephes expf polynomial): each term within 4 ulp of the
reference's ``np.exp`` for z > -87, and 0 instead of a value below 1.7e-38 for z < -87
(NaN in, NaN out); the float64 sums run in the same order. The tests bound the difference.
"""
from __future__ import annotations

import numba as nb
import numpy as np

INF = np.float32(np.inf)
_LOG2E = np.float32(1.4426950408889634)
_LN2_HI = np.float32(0.693359375)
_LN2_LO = np.float32(-2.12194440e-4)
_ZMIN = np.float32(-87.0)
_MAGIC = np.float32(12582912.0)  # 1.5 * 2**23: x + _MAGIC - _MAGIC rounds x to an integer


@nb.njit(cache=True, nogil=True)
def exp_neg(z, out, bits):
    """out[i] = exp(z[i]) in float32 for z <= 0 (the terms of the softmax-style measures):
    within 4 ulp of ``np.exp`` for z > -87 (3 measured over 3e6 points) (Cody-Waite reduction, Cephes expf polynomial, 2**n
    from its exponent bits), 0 for z <= -87 (``np.exp`` gives < 1.7e-38 there), NaN for NaN.
    ``bits``: int32 scratch of the same length. Branch-free: both loops vectorise."""
    scale = bits.view(np.float32)
    for i in range(z.shape[0]):
        zc = max(z[i], _ZMIN)  # NaN -> _ZMIN (fixed below)
        zc = min(zc, np.float32(0.0))
        n = (zc * _LOG2E + _MAGIC) - _MAGIC  # round to nearest, exact
        r = zc - n * _LN2_HI
        r = r - n * _LN2_LO
        p = np.float32(1.9875691500e-4)
        p = p * r + np.float32(1.3981999507e-3)
        p = p * r + np.float32(8.3334519073e-3)
        p = p * r + np.float32(4.1665795894e-2)
        p = p * r + np.float32(1.6666665459e-1)
        p = p * r + np.float32(5.0000001201e-1)
        out[i] = p * (r * r) + r + np.float32(1.0)
        bits[i] = (np.int32(n) + np.int32(127)) << np.int32(23)
    for i in range(z.shape[0]):
        v = z[i]
        e = out[i] * scale[i]
        out[i] = e if v > _ZMIN else (np.float32(0.0) if v == v else v)


@nb.njit(cache=True, nogil=True)
def _init_row(W, a1, i1, a2, i2, s, mx, n, nl, lv1, li1, lv2, li2):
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


@nb.njit(cache=True, nogil=True)
def _first_pass(cv, y, want_local, a1, i1, a2, i2, s, mx, n, nl, lv1, li1, lv2, li2):
    """Minimum / second minimum / finite sum, max, count and local minima of row y: the
    reference ``curve_stats`` loop on the row's views (branches: faster here than selects)."""
    D, H, W = cv.shape
    for d in range(D):
        row = cv[d, y]
        for x in range(W):
            v = row[x]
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
            lrow = cv[d - 1, y] if d > 0 else row
            rrow = cv[d + 1, y] if d + 1 < D else row
            for x in range(W):
                v = row[x]
                if not v < INF:
                    continue
                left = lrow[x] if d > 0 else INF
                right = rrow[x] if d + 1 < D else INF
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


@nb.njit(cache=True, nogil=True, inline="always")
def _accumulate(mode, d, k1, z, e, acc, acc2):
    W = z.shape[0]
    if mode == 0 or mode == 1:
        for x in range(W):
            acc[x] += e[x]
    elif mode == 2:
        for x in range(W):
            acc[x] += e[x] if d != k1[x] else np.float32(0.0)
    else:
        for x in range(W):
            ok = z[x] > _ZMIN
            acc[x] += e[x] if ok else np.float32(0.0)
            acc2[x] += (e[x] * z[x]) if ok else np.float32(0.0)


@nb.njit(cache=True, nogil=True)
def _exp_row(cv, y, m, k1, mode, mode_b, sc, acc, acc2, accb, accb2, z, e, bits):
    """The sums of ``exp_sums`` (reference kernel) for one row and mode ``mode`` into acc / acc2
    and, when ``mode_b`` >= 0 (a mode with the same exponent: 0 with 3, 1 with 2, at the same
    float32 scale), for ``mode_b`` into accb / accb2 from the same exp terms (z, e, bits: scratch)."""
    D, H, W = cv.shape
    for x in range(W):
        acc[x] = 0.0
        acc2[x] = 0.0
        accb[x] = 0.0
        accb2[x] = 0.0
    for d in range(D):
        row = cv[d, y]
        if mode == 0 or mode == 3:
            for x in range(W):
                z[x] = -(row[x] - m[x]) * sc
        else:
            for x in range(W):
                t = row[x] - m[x]
                z[x] = -(t * t) * sc
        exp_neg(z, e, bits)
        _accumulate(mode, d, k1, z, e, acc, acc2)
        if mode_b >= 0:
            _accumulate(mode_b, d, k1, z, e, accb, accb2)


@nb.njit(cache=True, nogil=True)
def _exp_out(mode, i1, acc, acc2, o):
    for x in range(o.shape[0]):
        if i1[x] < 0:
            o[x] = np.nan
        elif mode == 3:
            o[x] = acc2[x] / acc[x] - np.log(acc[x])
        else:
            o[x] = acc[x]


@nb.njit(cache=True, nogil=True)
def fused_rows(cv, y0, y1, want_local, want_nb, modes, scales, partner, c1, d1, c2, d2, csum, cmax, nfin,
               nloc, c2m, d2m, lo, hi, expo):
    """Rows y0:y1: the curve statistics of ``cost_measures_kernels.curve_stats`` (c2m, d2m,
    nloc with ``want_local``), the d1 neighbours of ``neighbours`` (``want_nb``) and, for each
    k, the sum of ``exp_sums`` with mode ``modes[k]`` and scale ``scales[k]`` into expo[k].
    ``partner[k]``: j > k whose exp terms are the same (computed once for both), -1 for none,
    -2 where k is an earlier mode's partner."""
    D, H, W = cv.shape
    lv1 = np.empty(W, np.float32)
    li1 = np.empty(W, np.int32)
    lv2 = np.empty(W, np.float32)
    li2 = np.empty(W, np.int32)
    acc = np.empty(W, np.float64)
    acc2 = np.empty(W, np.float64)
    accb = np.empty(W, np.float64)
    accb2 = np.empty(W, np.float64)
    z = np.empty(W, np.float32)
    e = np.empty(W, np.float32)
    bits = np.empty(W, np.int32)
    for y in range(y0, y1):
        a1, i1, a2, i2 = c1[y], d1[y], c2[y], d2[y]
        _init_row(W, a1, i1, a2, i2, csum[y], cmax[y], nfin[y], nloc[y], lv1, li1, lv2, li2)
        _first_pass(cv, y, want_local, a1, i1, a2, i2, csum[y], cmax[y], nfin[y], nloc[y], lv1, li1, lv2, li2)
        if want_local:
            b, bi, mx = c2m[y], d2m[y], cmax[y]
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
        if want_nb:
            for x in range(W):
                k = i1[x]
                if k < 0:
                    lo[y, x] = np.nan
                    hi[y, x] = np.nan
                    continue
                a = cv[k - 1, y, x] if k > 0 else INF
                bb = cv[k + 1, y, x] if k + 1 < D else INF
                if not a < INF:
                    a = bb
                if not bb < INF:
                    bb = a
                lo[y, x] = a if a < INF else np.nan
                hi[y, x] = bb if a < INF else np.nan
        for k in range(modes.shape[0]):
            if partner[k] == -2:  # computed with an earlier mode
                continue
            j = partner[k]
            _exp_row(cv, y, a1, i1, modes[k], modes[j] if j >= 0 else -1, scales[k], acc, acc2, accb, accb2,
                     z, e, bits)
            _exp_out(modes[k], i1, acc, acc2, expo[k, y])
            if j >= 0:
                _exp_out(modes[j], i1, accb, accb2, expo[j, y])


@nb.njit(cache=True, nogil=True)
def column_min(vol, y0, y1, out):
    """out[y, x] = min over d of vol[d, y, x] (``v < m`` updates, d ascending: NaN never wins,
    as in ``cost_measures_kernels.right_min_at_match``), +inf when no cost is finite."""
    D, H, W = vol.shape
    for y in range(y0, y1):
        m = out[y]
        for x in range(W):
            m[x] = INF
        for d in range(D):
            row = vol[d, y]
            for x in range(W):
                v = row[x]
                m[x] = v if v < m[x] else m[x]


@nb.njit(cache=True, nogil=True)
def dts_rows(pos, y0, y1, out):
    """Rows y0:y1 of DTS from the self-matching volume ``pos`` (T+1, H, W) alone: out[y, x] = min over
    t = 1..T of pos[t, y, x] and pos[t, y, x + t] (the offset -t cost, ``adcensus.self_matching_volumes``'
    ``neg``), NaN where none is finite. The same values as the minimum over ``pos[1:]`` and ``neg[1:]``
    (a minimum is exact in any order; ``pos`` holds no NaN: AD-Census costs of a uint8 image)."""
    T1, H, W = pos.shape
    for y in range(y0, y1):
        o = out[y]
        for x in range(W):
            o[x] = INF
        for t in range(1, T1):
            r = pos[t, y]
            for x in range(W):
                v = r[x]
                o[x] = v if v < o[x] else o[x]
            rs = r[t:]
            for x in range(W - t):
                v = rs[x]
                o[x] = v if v < o[x] else o[x]
        for x in range(W):
            if not o[x] < INF:
                o[x] = np.nan


@nb.njit(cache=True, nogil=True)
def samm_rows(cv, pos, d1, y0, y1, out):
    """``cost_measures_kernels.samm`` (bitwise: the same float64 sums in the same order of d) for
    rows y0:y1, from the self-matching volume ``pos`` (T+1, H, W) alone (the offset -t curve is
    pos[t, y, x + t], +inf past the image's edge: the reference's ``lln``). The row's self curves
    are first copied to one (2T+1, W) buffer (``buf[T + t] = s(t)``) so the look-ups at t = d - d1
    stay in cache."""
    D, H, W = cv.shape
    T = pos.shape[0] - 1
    buf = np.empty((2 * T + 1, W), np.float32)
    n = np.empty(W, np.float64)
    sa = np.empty(W, np.float64)
    sb = np.empty(W, np.float64)
    saa = np.empty(W, np.float64)
    sbb = np.empty(W, np.float64)
    sab = np.empty(W, np.float64)
    for y in range(y0, y1):
        for t in range(T + 1):
            r, bp = pos[t, y], buf[T + t]
            for x in range(W):
                bp[x] = r[x]
            if t > 0:
                bn, rs = buf[T - t], r[t:]
                for x in range(W - t):  # two loops without a select: both vectorise
                    bn[x] = rs[x]
                for x in range(W - t, W):
                    bn[x] = INF
        for x in range(W):
            n[x] = 0.0
            sa[x] = 0.0
            sb[x] = 0.0
            saa[x] = 0.0
            sbb[x] = 0.0
            sab[x] = 0.0
        k1 = d1[y]
        for d in range(D):
            row = cv[d, y]
            for x in range(W):
                k = k1[x]
                t = d - k
                if k < 0 or t > T or t < -T:
                    continue
                a = np.float64(row[x])
                b = np.float64(buf[T + t, x])
                if a < np.inf and b < np.inf:
                    n[x] += 1.0
                    sa[x] += a
                    sb[x] += b
                    saa[x] += a * a
                    sbb[x] += b * b
                    sab[x] += a * b
        for x in range(W):
            if k1[x] < 0 or n[x] < 2:
                out[y, x] = np.nan
                continue
            cab = n[x] * sab[x] - sa[x] * sb[x]
            caa = n[x] * saa[x] - sa[x] * sa[x]
            cbb = n[x] * sbb[x] - sb[x] * sb[x]
            if caa <= 1e-9 * n[x] * saa[x] or cbb <= 1e-9 * n[x] * sbb[x]:
                out[y, x] = 0.0
                continue
            den = np.sqrt(caa * cbb)
            out[y, x] = cab / den if den > 0 else 0.0
