"""Compiled (numba) kernels for DDCV; the plain NumPy reference lives in :mod:`confbench.methods.ddcv`.

Every kernel here computes *exactly* what its NumPy counterpart computes:

* the same float32 differences ``R(p) - R(q)``, ``D(p) - D(q)`` and float32 comparisons;
* integer vote counts (paper variant, uniform weights) and integer against-weights (reference
  variant), whose sums do not depend on the summation order, so that symmetric pair
  evaluation with scattered adds gives the same numbers as the NumPy loop over offsets;
* float sums (gamma partial sums, Gaussian weight sums, weighted paper votes) accumulated per
  pixel in the same offset order as the NumPy reference; per-row totals are summed
  sequentially and the caller reduces them with one shared NumPy call.

No ``fastmath`` anywhere: reassociating float sums would break the equality above.
Invalid pixels are coded as NaN in both float32 maps by the ``prep_*`` kernels, so a pair is
valid iff both differences are non-NaN (``x == x``).

Kernels are compiled lazily on first use and cached on disk (``cache=True``). The paper
variant's default path (uniform weights, windows reaching <= 8 px) runs on the explicit-SIMD
LLVM IR kernels of the second half of this module (``ir_gamma``, ``ir_votes``, compiled per
process with llvmlite); the auto-vectorised numba kernels above serve the other options and
``backend="numba-auto"``.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange


# --------------------------------------------------------------------------------------------
# input preparation: C-contiguous float32 in (the caller converts), NaN-coded float32 out
# --------------------------------------------------------------------------------------------
@njit(parallel=True, cache=True)
def prep_paper(D, R, negate):
    """float32 copies of D and R; both NaN where D or R is non-finite; R negated if ``negate``."""
    H, W = D.shape
    Do = np.empty((H, W), np.float32)
    Ro = np.empty((H, W), np.float32)
    nan = np.float32(np.nan)
    for i in prange(H):
        for j in range(W):
            d = np.float32(D[i, j])
            r = np.float32(R[i, j])
            if negate:
                r = -r
            if np.isfinite(d) and np.isfinite(r):
                Do[i, j] = d
                Ro[i, j] = r
            else:
                Do[i, j] = nan
                Ro[i, j] = nan
    return Do, Ro


@njit(parallel=True, cache=True)
def prep_ref(D, R, negate):
    """Reference-variant inputs: D NaN where non-finite or <= 0, R NaN where non-finite."""
    H, W = D.shape
    Do = np.empty((H, W), np.float32)
    Ro = np.empty((H, W), np.float32)
    nan = np.float32(np.nan)
    zero = np.float32(0.0)
    for i in prange(H):
        for j in range(W):
            d = np.float32(D[i, j])
            r = np.float32(R[i, j])
            if negate:
                r = -r
            Do[i, j] = d if (np.isfinite(d) and d > zero) else nan
            Ro[i, j] = r if np.isfinite(r) else nan
    return Do, Ro


# --------------------------------------------------------------------------------------------
# gamma sums
# --------------------------------------------------------------------------------------------
@njit(inline="always")
def _gamma_px(D, R, accR, accD, i, iq, odj, k, g, j):
    z = np.float32(0.0)
    W = D.shape[1]
    for kk in range(k, k + g):
        jq = j + odj[kk]
        if jq >= 0 and jq < W:
            x = abs(R[i, j] - R[iq, jq])
            y = abs(D[i, j] - D[iq, jq])
            accR[j] += x if x > z else z
            accD[j] += y if y > z else z


@njit(parallel=True, cache=True)
def gamma_rows_pairs(D, R, odi, odj, radius, dilation, do_gamma):
    """Per-row gamma sums and the column counts of valid pixels, in one parallel pass.

    ``D``/``R`` NaN-coded float32 *with NaN at the same pixels* (``prep_paper``). If
    ``do_gamma``: for each pixel p the float32 absolute differences of its valid pairs
    (p, p + o), o in (odi, odj), are added to a float32 accumulator in offset order
    (``x if x > 0 else 0`` drops the NaN of invalid pairs); each row's accumulators are then
    summed sequentially in float64 in column order. Also returns ``col[i, j]`` = number of
    valid pixels (i + a·dilation, j), |a| <= radius, inside the image (int32), the first half
    of the separable neighbour count. Returns (rowsR, rowsD, col).

    Register blocking: offsets of the same row (consecutive in ``odi``) are taken up to 4 at a
    time in one vectorised column loop that adds them to the accumulators in offset order
    (each pixel's float32 summation order is unchanged); the border columns where only some
    offsets of a group are inside are done per pixel, in offset order too.
    """
    H, W = D.shape
    K = odi.shape[0]
    rowsR = np.zeros(H, np.float64)
    rowsD = np.zeros(H, np.float64)
    col = np.zeros((H, W), np.int32)
    z = np.float32(0.0)
    for i in prange(H):
        c = col[i]
        for a in range(-radius, radius + 1):
            iv = i + a * dilation
            if iv < 0 or iv >= H:
                continue
            row = D[iv]
            for j in range(W):
                c[j] += np.int32(row[j] == row[j])
        if not do_gamma:
            continue
        accR = np.zeros(W, np.float32)
        accD = np.zeros(W, np.float32)
        k = 0
        while k < K:
            di = odi[k]
            iq = i + di
            g = 1
            while g < 4 and k + g < K and odi[k + g] == di:
                g += 1
            if iq < 0 or iq >= H:
                k += g
                continue
            a0 = 0
            a1 = W
            for kk in range(k, k + g):
                a0 = max(a0, -odj[kk])
                a1 = min(a1, W - odj[kk])
            if a1 < a0:
                a1 = a0
            for j in range(0, min(a0, W)):
                _gamma_px(D, R, accR, accD, i, iq, odj, k, g, j)
            for j in range(max(a1, 0), W):
                _gamma_px(D, R, accR, accD, i, iq, odj, k, g, j)
            n = a1 - a0
            if n > 0:
                rp = R[i, a0:a1]
                dp = D[i, a0:a1]
                aR = accR[a0:a1]
                aD = accD[a0:a1]
                d1 = odj[k]
                rq1 = R[iq, a0 + d1:a1 + d1]
                dq1 = D[iq, a0 + d1:a1 + d1]
                if g == 4:
                    d2 = odj[k + 1]
                    rq2 = R[iq, a0 + d2:a1 + d2]
                    dq2 = D[iq, a0 + d2:a1 + d2]
                    d3 = odj[k + 2]
                    rq3 = R[iq, a0 + d3:a1 + d3]
                    dq3 = D[iq, a0 + d3:a1 + d3]
                    d4 = odj[k + 3]
                    rq4 = R[iq, a0 + d4:a1 + d4]
                    dq4 = D[iq, a0 + d4:a1 + d4]
                    for t in range(n):
                        rr = rp[t]
                        dd0 = dp[t]
                        sr = aR[t]
                        sd = aD[t]
                        x = abs(rr - rq1[t])
                        y = abs(dd0 - dq1[t])
                        sr = sr + (x if x > z else z)
                        sd = sd + (y if y > z else z)
                        x = abs(rr - rq2[t])
                        y = abs(dd0 - dq2[t])
                        sr = sr + (x if x > z else z)
                        sd = sd + (y if y > z else z)
                        x = abs(rr - rq3[t])
                        y = abs(dd0 - dq3[t])
                        sr = sr + (x if x > z else z)
                        sd = sd + (y if y > z else z)
                        x = abs(rr - rq4[t])
                        y = abs(dd0 - dq4[t])
                        sr = sr + (x if x > z else z)
                        sd = sd + (y if y > z else z)
                        aR[t] = sr
                        aD[t] = sd
                elif g == 3:
                    d2 = odj[k + 1]
                    rq2 = R[iq, a0 + d2:a1 + d2]
                    dq2 = D[iq, a0 + d2:a1 + d2]
                    d3 = odj[k + 2]
                    rq3 = R[iq, a0 + d3:a1 + d3]
                    dq3 = D[iq, a0 + d3:a1 + d3]
                    for t in range(n):
                        rr = rp[t]
                        dd0 = dp[t]
                        sr = aR[t]
                        sd = aD[t]
                        x = abs(rr - rq1[t])
                        y = abs(dd0 - dq1[t])
                        sr = sr + (x if x > z else z)
                        sd = sd + (y if y > z else z)
                        x = abs(rr - rq2[t])
                        y = abs(dd0 - dq2[t])
                        sr = sr + (x if x > z else z)
                        sd = sd + (y if y > z else z)
                        x = abs(rr - rq3[t])
                        y = abs(dd0 - dq3[t])
                        sr = sr + (x if x > z else z)
                        sd = sd + (y if y > z else z)
                        aR[t] = sr
                        aD[t] = sd
                elif g == 2:
                    d2 = odj[k + 1]
                    rq2 = R[iq, a0 + d2:a1 + d2]
                    dq2 = D[iq, a0 + d2:a1 + d2]
                    for t in range(n):
                        rr = rp[t]
                        dd0 = dp[t]
                        sr = aR[t]
                        sd = aD[t]
                        x = abs(rr - rq1[t])
                        y = abs(dd0 - dq1[t])
                        sr = sr + (x if x > z else z)
                        sd = sd + (y if y > z else z)
                        x = abs(rr - rq2[t])
                        y = abs(dd0 - dq2[t])
                        sr = sr + (x if x > z else z)
                        sd = sd + (y if y > z else z)
                        aR[t] = sr
                        aD[t] = sd
                elif g == 1:
                    for t in range(n):
                        rr = rp[t]
                        dd0 = dp[t]
                        sr = aR[t]
                        sd = aD[t]
                        x = abs(rr - rq1[t])
                        y = abs(dd0 - dq1[t])
                        sr = sr + (x if x > z else z)
                        sd = sd + (y if y > z else z)
                        aR[t] = sr
                        aD[t] = sd
            k += g
        sR = 0.0
        sD = 0.0
        for j in range(W):
            sR += np.float64(accR[j])
            sD += np.float64(accD[j])
        rowsR[i] = sR
        rowsD[i] = sD
    return rowsR, rowsD, col


@njit(parallel=True, cache=True)
def gamma_rows_clamped(D, R, odi, odj):
    """Reference-variant gamma sums: offsets with replicate (clamped) borders, no validity mask.

    ``D`` is the disparity with invalid pixels set to 0 (as the authors' code sees it), ``R``
    may hold NaN: R-pairs with a NaN are left out of the R sum and count. Per pixel, float64
    accumulation in offset order; rows summed sequentially. Returns
    (rowsR, rowsD, rowsNR, rowsND): per-row float64 sums of |dR|, |dD| and their pair counts.
    """
    H, W = D.shape
    K = odi.shape[0]
    rowsR = np.zeros(H, np.float64)
    rowsD = np.zeros(H, np.float64)
    rowsNR = np.zeros(H, np.float64)
    rowsND = np.zeros(H, np.float64)
    for i in prange(H):
        accR = np.zeros(W, np.float64)
        accD = np.zeros(W, np.float64)
        cntR = np.zeros(W, np.int64)
        rp = R[i]
        dp = D[i]
        for k in range(K):
            iq = min(max(i + odi[k], 0), H - 1)
            dj = odj[k]
            rq = R[iq]
            dq = D[iq]
            # interior columns (no clamping needed), vectorisable
            j0 = max(0, -dj)
            j1 = min(W, W - dj)
            n = j1 - j0
            if n > 0:
                a_r = accR[j0:j1]
                a_d = accD[j0:j1]
                c_r = cntR[j0:j1]
                pr = rp[j0:j1]
                pd = dp[j0:j1]
                qr = rq[j0 + dj:j1 + dj]
                qd = dq[j0 + dj:j1 + dj]
                for t in range(n):
                    dr = qr[t] - pr[t]
                    okr = dr == dr
                    a_r[t] += np.float64(abs(dr)) if okr else 0.0
                    c_r[t] += 1 if okr else 0
                    a_d[t] += np.float64(abs(qd[t] - pd[t]))
            # clamped border columns
            for jj in range(max(0, j0) + max(0, W - j1)):
                j = jj if jj < j0 else j1 + (jj - j0)
                jq = min(max(j + dj, 0), W - 1)
                dr = rq[jq] - rp[j]
                okr = dr == dr
                accR[j] += np.float64(abs(dr)) if okr else 0.0
                cntR[j] += 1 if okr else 0
                accD[j] += np.float64(abs(dq[jq] - dp[j]))
        sR = 0.0
        sD = 0.0
        nR = 0
        for j in range(W):
            sR += accR[j]
            sD += accD[j]
            nR += cntR[j]
        rowsR[i] = sR
        rowsD[i] = sD
        rowsNR[i] = nR
        rowsND[i] = K * W
    return rowsR, rowsD, rowsNR, rowsND


# --------------------------------------------------------------------------------------------
# votes
# --------------------------------------------------------------------------------------------
@njit(inline="always")
def _paper_vote(dr, dd, g_lo, g_hi, mild, jump, printed):
    """True for a positive vote of the paper variant (prose or as-printed F_VC), else False.

    Branch-free (bitwise logic) so that the loops vectorise. F_RC is the paper's
    ``Θ(dR·dD)`` on the float32 product; NaN (invalid pair) gives False.
    """
    zero = np.float32(0.0)
    adr = abs(dr)
    add = abs(dd)
    rc = dr * dd >= zero
    if printed:
        return rc & ((adr < g_hi) | (add <= jump)) & ((adr > g_lo) | (add >= mild))
    return rc & ((adr > g_lo) | (add <= mild)) & ((adr < g_hi) | (add >= jump))


@njit(parallel=True, cache=True)
def paper_conf_sym(D, R, col, odi, odj, radius, dilation, g_lo, g_hi, mild, jump, printed,
                   count_centre, nblocks):
    """Paper-variant confidence with uniform weights, float32 (H, W).

    Votes: ``odi``/``odj`` is the *forward* half of the window (each unordered pair once,
    di >= 0); each pair's vote (an integer) is added to both ends. Rows are split into
    ``nblocks`` blocks, each with a private buffer extending ``max(di)`` rows below the
    block (no write races); the buffers are merged in the second pass, which also finishes the
    separable neighbour count ``m`` from ``col`` (see ``gamma_rows_pairs``) and writes
    ``C = votes / m`` (float32 division of exact integers; ``(votes + 1) / (m + 1)`` with
    ``count_centre``), 0 for an invalid centre or m == 0.

    The buffers are uint16 (a pixel has < 65536 neighbours: radius <= 127; the caller checks),
    which halves the read-modify-write traffic compared with int32.

    ``odi``/``odj`` must be ``window_offsets(radius, dilation, forward=True)``: the di == 0
    offsets are taken from them, the di > 0 offsets are enumerated as (a·dilation, b·dilation),
    a = 1..radius, with up to 3 rows a at a time per column loop (the p-side buffer is then
    read-modified-written once per 3 pairs instead of once per pair).
    """
    H, W = D.shape
    K = odi.shape[0]
    maxdi = radius * dilation
    rows_per = (H + nblocks - 1) // nblocks
    nb = (H + rows_per - 1) // rows_per
    BR = rows_per + maxdi
    buf = np.zeros((nb, BR, W), np.uint16)
    for b in prange(nb):
        r0 = b * rows_per
        r1 = min(H, r0 + rows_per)
        tmp = np.empty(W, np.uint16)
        for i in range(r0, r1):
            li = i - r0
            for k in range(K):
                di = odi[k]
                dj = odj[k]
                if di != 0:
                    continue
                j0 = max(0, -dj)
                j1 = min(W, W - dj)
                n = j1 - j0
                if n <= 0:
                    continue
                rp = R[i, j0:j1]
                dp = D[i, j0:j1]
                rq = R[i, j0 + dj:j1 + dj]
                dq = D[i, j0 + dj:j1 + dj]
                ap = buf[b, li, j0:j1]
                aq = buf[b, li, j0 + dj:j1 + dj]
                for t in range(n):
                    tmp[t] = np.uint16(_paper_vote(rp[t] - rq[t], dp[t] - dq[t],
                                                   g_lo, g_hi, mild, jump, printed))
                for t in range(n):
                    ap[t] += tmp[t]
                for t in range(n):
                    aq[t] += tmp[t]
            for a0 in range(1, radius + 1, 3):
                g = 0
                while g < 3 and a0 + g <= radius and i + (a0 + g) * dilation < H:
                    g += 1
                if g == 0:
                    continue
                for bo in range(-radius, radius + 1):
                    dj = bo * dilation
                    j0 = max(0, -dj)
                    j1 = min(W, W - dj)
                    n = j1 - j0
                    if n <= 0:
                        continue
                    rp = R[i, j0:j1]
                    dp = D[i, j0:j1]
                    ap = buf[b, li, j0:j1]
                    if g == 3:
                        e1 = (a0 + 0) * dilation
                        rq1 = R[i + e1, j0 + dj:j1 + dj]
                        dq1 = D[i + e1, j0 + dj:j1 + dj]
                        aq1 = buf[b, li + e1, j0 + dj:j1 + dj]
                        e2 = (a0 + 1) * dilation
                        rq2 = R[i + e2, j0 + dj:j1 + dj]
                        dq2 = D[i + e2, j0 + dj:j1 + dj]
                        aq2 = buf[b, li + e2, j0 + dj:j1 + dj]
                        e3 = (a0 + 2) * dilation
                        rq3 = R[i + e3, j0 + dj:j1 + dj]
                        dq3 = D[i + e3, j0 + dj:j1 + dj]
                        aq3 = buf[b, li + e3, j0 + dj:j1 + dj]
                        for t in range(n):
                            rr = rp[t]
                            dd0 = dp[t]
                            v1 = np.uint16(_paper_vote(rr - rq1[t], dd0 - dq1[t], g_lo, g_hi, mild, jump, printed))
                            v2 = np.uint16(_paper_vote(rr - rq2[t], dd0 - dq2[t], g_lo, g_hi, mild, jump, printed))
                            v3 = np.uint16(_paper_vote(rr - rq3[t], dd0 - dq3[t], g_lo, g_hi, mild, jump, printed))
                            ap[t] += v1 + v2 + v3
                            aq1[t] += v1
                            aq2[t] += v2
                            aq3[t] += v3
                    elif g == 2:
                        e1 = (a0 + 0) * dilation
                        rq1 = R[i + e1, j0 + dj:j1 + dj]
                        dq1 = D[i + e1, j0 + dj:j1 + dj]
                        aq1 = buf[b, li + e1, j0 + dj:j1 + dj]
                        e2 = (a0 + 1) * dilation
                        rq2 = R[i + e2, j0 + dj:j1 + dj]
                        dq2 = D[i + e2, j0 + dj:j1 + dj]
                        aq2 = buf[b, li + e2, j0 + dj:j1 + dj]
                        for t in range(n):
                            rr = rp[t]
                            dd0 = dp[t]
                            v1 = np.uint16(_paper_vote(rr - rq1[t], dd0 - dq1[t], g_lo, g_hi, mild, jump, printed))
                            v2 = np.uint16(_paper_vote(rr - rq2[t], dd0 - dq2[t], g_lo, g_hi, mild, jump, printed))
                            ap[t] += v1 + v2
                            aq1[t] += v1
                            aq2[t] += v2
                    elif g == 1:
                        e1 = (a0 + 0) * dilation
                        rq1 = R[i + e1, j0 + dj:j1 + dj]
                        dq1 = D[i + e1, j0 + dj:j1 + dj]
                        aq1 = buf[b, li + e1, j0 + dj:j1 + dj]
                        for t in range(n):
                            rr = rp[t]
                            dd0 = dp[t]
                            v1 = np.uint16(_paper_vote(rr - rq1[t], dd0 - dq1[t], g_lo, g_hi, mild, jump, printed))
                            ap[t] += v1
                            aq1[t] += v1
    out = np.empty((H, W), np.float32)
    one = np.float32(1.0)
    zero = np.float32(0.0)
    for i in prange(H):
        b = i // rows_per
        votes = buf[b, i - b * rows_per].astype(np.int32)
        bb = b - 1
        while bb >= 0 and i - bb * rows_per < BR:
            prev = buf[bb, i - bb * rows_per]
            for j in range(W):
                votes[j] += prev[j]
            bb -= 1
        m = np.zeros(W, np.int32)
        c = col[i]
        for bo in range(-radius, radius + 1):
            dj = bo * dilation
            j0 = max(0, -dj)
            j1 = min(W, W - dj)
            n = j1 - j0
            if n <= 0:
                continue
            mo = m[j0:j1]
            cq = c[j0 + dj:j1 + dj]
            for t in range(n):
                mo[t] += cq[t]
        drow = D[i]
        orow = out[i]
        for j in range(W):
            d = drow[j]
            mm = m[j] - 1
            if d != d or mm <= 0:
                orow[j] = zero
            elif count_centre:
                orow[j] = (np.float32(votes[j]) + one) / (np.float32(mm) + one)
            else:
                orow[j] = np.float32(votes[j]) / np.float32(mm)
    return out


@njit(parallel=True, cache=True)
def gather_weighted(D, R, tdi, tdj, tw, wc, g_lo, g_hi, mild, jump, printed):
    """Paper variant with non-uniform tap weights: per-pixel gather over taps (di, dj, w).

    ``num = wc + Σ w·vote`` and ``den = wc + Σ w·valid`` accumulated in float64 in tap order
    (the NumPy reference adds in the same order, so results are bitwise equal); ``wc`` is the
    centre weight (``count_centre``; the centre must not be among the taps). Returns
    ``num / den`` as float32 (H, W); invalid centre or den == 0 → 0.
    """
    H, W = D.shape
    K = tdi.shape[0]
    out = np.empty((H, W), np.float32)
    zero = np.float32(0.0)
    for i in prange(H):
        num = np.empty(W, np.float64)
        den = np.empty(W, np.float64)
        for j in range(W):
            den[j] = wc
            num[j] = wc
        for k in range(K):
            di = tdi[k]
            dj = tdj[k]
            w = tw[k]
            iq = i + di
            if iq < 0 or iq >= H:
                continue
            j0 = max(0, -dj)
            j1 = min(W, W - dj)
            n = j1 - j0
            if n <= 0:
                continue
            rp = R[i, j0:j1]
            dp = D[i, j0:j1]
            rq = R[iq, j0 + dj:j1 + dj]
            dq = D[iq, j0 + dj:j1 + dj]
            nm = num[j0:j1]
            dn = den[j0:j1]
            for t in range(n):
                dr = rp[t] - rq[t]
                dd = dp[t] - dq[t]
                ok = (dr == dr) & (dd == dd)
                v = _paper_vote(dr, dd, g_lo, g_hi, mild, jump, printed)
                nm[t] += w if (ok & v) else 0.0
                dn[t] += w if ok else 0.0
        for j in range(W):
            d = D[i, j]
            if d != d or den[j] == 0.0:
                out[i, j] = zero
            else:
                out[i, j] = np.float32(num[j] / den[j])
    return out


# --------------------------------------------------------------------------------------------
# reference variant: symmetric against-votes with exact integer weights
# --------------------------------------------------------------------------------------------
@njit(inline="always")
def _ref_against(dr, dd, t_dir, t_jump, t_stable, flat_px, jump_px):
    """True when a neighbour votes against (authors' three rules); False for NaN (invalid)."""
    zero = np.float32(0.0)
    adr = abs(dr)
    add = abs(dd)
    return ((((dr > t_dir) & (dd < zero)) | ((dr < -t_dir) & (dd > zero)))
            | ((adr > t_jump) & (add < flat_px)) | ((adr < t_stable) & (add > jump_px)))


@njit(parallel=True, cache=True)
def ref_den(D, R, w1, radius, dilation):
    """Σ over valid taps (incl. the centre) of w1[a]·w1[b], separable, float64 (H, W).

    Per pixel: ``den = Σ_a w1[a] · (Σ_b w1[b] · valid(i + a·dil, j + b·dil))`` in this order
    (a and b ascending); a tap is valid when inside the image with D and R not NaN.
    """
    H, W = D.shape
    hs = np.zeros((H, W), np.float64)
    for i in prange(H):
        v = np.empty(W, np.float64)
        drow = D[i]
        rrow = R[i]
        for j in range(W):
            v[j] = 1.0 if ((drow[j] == drow[j]) & (rrow[j] == rrow[j])) else 0.0
        h = hs[i]
        for b in range(-radius, radius + 1):
            dj = b * dilation
            j0 = max(0, -dj)
            j1 = min(W, W - dj)
            n = j1 - j0
            if n <= 0:
                continue
            wb = w1[b + radius]
            ho = h[j0:j1]
            vq = v[j0 + dj:j1 + dj]
            for t in range(n):
                ho[t] += wb * vq[t]
    den = np.zeros((H, W), np.float64)
    for i in prange(H):
        d = den[i]
        for a in range(-radius, radius + 1):
            iq = i + a * dilation
            if iq < 0 or iq >= H:
                continue
            wa = w1[a + radius]
            h = hs[iq]
            for j in range(W):
                d[j] += wa * h[j]
    return den


@njit(parallel=True, cache=True)
def ref_conf_sym(D, R, den, odi, odj, wq, scale, t_dir, t_jump, t_stable, flat_px, jump_px,
                 nblocks):
    """Reference-variant confidence ``1 − num / den``, float32 (H, W).

    ``num(p) = Σ_q wq·against(p, q)`` over the forward offsets (odi, odj) with integer weights
    ``wq`` (int32, weight · 2**shift rounded, see ``ddcv.ref_weights_int``); against-votes are
    symmetric, so each unordered pair is evaluated once and added to both ends (row blocks
    with private int32 buffers, as
    in ``paper_conf_sym``). Integer sums make the result independent of summation order.
    ``num`` is converted with ``scale`` (2**-shift). Invalid centre → 0.
    """
    H, W = D.shape
    K = odi.shape[0]
    maxdi = 0
    for k in range(K):
        maxdi = max(maxdi, odi[k])
    rows_per = (H + nblocks - 1) // nblocks
    nb = (H + rows_per - 1) // rows_per
    BR = rows_per + maxdi
    buf = np.zeros((nb, BR, W), np.int32)
    for b in prange(nb):
        r0 = b * rows_per
        r1 = min(H, r0 + rows_per)
        tmp = np.empty(W, np.int32)
        for i in range(r0, r1):
            li = i - r0
            for k in range(K):
                di = odi[k]
                dj = odj[k]
                w = wq[k]
                iq = i + di
                if iq >= H:
                    continue
                j0 = max(0, -dj)
                j1 = min(W, W - dj)
                n = j1 - j0
                if n <= 0:
                    continue
                rp = R[i, j0:j1]
                dp = D[i, j0:j1]
                rq = R[iq, j0 + dj:j1 + dj]
                dq = D[iq, j0 + dj:j1 + dj]
                ap = buf[b, li, j0:j1]
                aq = buf[b, li + di, j0 + dj:j1 + dj]
                if di == 0:
                    for t in range(n):
                        tmp[t] = w if _ref_against(rq[t] - rp[t], dq[t] - dp[t], t_dir, t_jump,
                                                   t_stable, flat_px, jump_px) else 0
                    for t in range(n):
                        ap[t] += tmp[t]
                    for t in range(n):
                        aq[t] += tmp[t]
                else:
                    for t in range(n):
                        v = w if _ref_against(rq[t] - rp[t], dq[t] - dp[t], t_dir, t_jump,
                                              t_stable, flat_px, jump_px) else 0
                        ap[t] += v
                        aq[t] += v
    out = np.empty((H, W), np.float32)
    zero = np.float32(0.0)
    for i in prange(H):
        b = i // rows_per
        num = buf[b, i - b * rows_per].copy()
        bb = b - 1
        while bb >= 0 and i - bb * rows_per < BR:
            prev = buf[bb, i - bb * rows_per]
            for j in range(W):
                num[j] += prev[j]
            bb -= 1
        drow = D[i]
        rrow = R[i]
        dn = den[i]
        orow = out[i]
        for j in range(W):
            if drow[j] != drow[j] or rrow[j] != rrow[j] or dn[j] <= 0.0:
                orow[j] = zero
            else:
                orow[j] = np.float32(1.0 - (np.float64(num[j]) * scale) / dn[j])
    return out


# ============================================================================================
# Explicit-SIMD kernels (paper variant, uniform weights): LLVM IR with 16-lane vectors
# ============================================================================================
# numba/LLVM auto-vectorises the kernels above with 256-bit vectors on AVX-512 CPUs (LLVM's
# "prefer-256-bit" tuning) and cannot keep per-pixel accumulators in registers across all 60
# window offsets (its runtime alias checks explode). The kernels below are written directly as
# LLVM IR over <16 x float> vectors (one vector = 16 consecutive pixels of a row), compiled with
# llvmlite (numba's own LLVM binding) for the host CPU with ``"min-legal-vector-width"="512"``:
# zmm registers where the CPU has AVX-512, two ymm / four xmm halves elsewhere (same results).
# Only IEEE-exact operations are used (fsub, fmul, fabs, ordered compares, fadd in a fixed
# order, integer adds; no fast-math flags, no FMA contraction), so they compute bitwise what
# the NumPy reference computes. Inputs are NaN-padded copies (``simd_prep``): a window
# offset that falls outside the image meets a NaN, which adds +0 to a gamma sum (identical to
# skipping it, as every term is >= +0) and never votes, so no border code is needed.
#
# Threads: every pass of this pipeline runs in row blocks on one thread pool of
# ``numba.get_num_threads()`` workers: the IR kernels through ctypes (which releases the GIL),
# the numba ones (prep, merge) compiled ``nogil``. Workers block instead of spinning at the end of
# a pass, which keeps a shared, oversubscribed machine's cores for useful work.

SIMD_LANES = 16
SIMD_PAD = 16  # left/right padding in pixels (>= radius * dilation); rows: radius*dilation below


@njit(cache=True, nogil=True)
def prep_paper_padded_rows(D, R, negate, Dp, Rp, r0, r1, pad_left):
    """Rows [r0, r1) of the NaN-padded float32 copies ``Dp``/``Rp`` ((H + pad rows, Wp)): the
    image at columns [pad_left, pad_left + W), NaN wherever D or R is not finite (as
    ``prep_paper``) and in the padding (rows >= H too); R negated if ``negate``."""
    H, W = D.shape
    Wp = Dp.shape[1]
    nan = np.float32(np.nan)
    for i in range(r0, r1):
        dr = Dp[i]
        rr = Rp[i]
        if i >= H:
            for j in range(Wp):
                dr[j] = nan
                rr[j] = nan
            continue
        for j in range(pad_left):
            dr[j] = nan
            rr[j] = nan
        for j in range(pad_left + W, Wp):
            dr[j] = nan
            rr[j] = nan
        drow = D[i]
        rrow = R[i]
        do = dr[pad_left:pad_left + W]
        ro = rr[pad_left:pad_left + W]
        for j in range(W):
            d = np.float32(drow[j])
            r = np.float32(rrow[j])
            if negate:
                r = -r
            ok = np.isfinite(d) & np.isfinite(r)
            do[j] = d if ok else nan
            ro[j] = r if ok else nan


@njit(cache=True, nogil=True)
def merge_votes_rows(buf, rows_per, pad_left, Dp, H, W, radius, dilation, count_centre, out, r0, r1):
    """Rows [r0, r1) of ``C``: sum the row blocks' uint16 vote buffers (see ``ir_votes``), count
    the valid neighbours ``m`` (separable: valid pixels (i + a·dil, j) summed over a, then over
    b) and write ``C = votes / m`` exactly as ``paper_conf_sym`` does (float32 division of exact
    integers; ``(votes + 1) / (m + 1)`` with ``count_centre``; 0 for an invalid centre or no
    valid neighbour). ``Dp``: the NaN-padded disparity."""
    nb, BR, Wb = buf.shape
    one = np.float32(1.0)
    zero = np.float32(0.0)
    L = pad_left
    reach = radius * dilation
    votes = np.empty(W, np.int32)
    c = np.empty(W + 2 * reach, np.int32)
    m = np.empty(W, np.int32)
    for i in range(r0, r1):
        b = i // rows_per
        own = buf[b, i - b * rows_per, L:L + W]
        for j in range(W):
            votes[j] = own[j]
        bb = b - 1
        while bb >= 0 and i - bb * rows_per < BR:
            prev = buf[bb, i - bb * rows_per, L:L + W]
            for j in range(W):
                votes[j] += prev[j]
            bb -= 1
        if i == r0 or dilation != 1:  # full vertical count of the 2r+1 tap rows
            c[:] = 0
            for a in range(-radius, radius + 1):
                iv = i + a * dilation
                if iv < 0 or iv >= H:
                    continue
                row = Dp[iv, L - reach:L + W + reach]
                for j in range(W + 2 * reach):
                    c[j] += np.int32(row[j] == row[j])
        else:  # dilation 1: slide the tap rows i-1-r..i-1+r down to i-r..i+r (exact integers)
            ib = i + radius
            ia = i - 1 - radius
            if ib < H:
                row = Dp[ib, L - reach:L + W + reach]
                for j in range(W + 2 * reach):
                    c[j] += np.int32(row[j] == row[j])
            if ia >= 0:
                row = Dp[ia, L - reach:L + W + reach]
                for j in range(W + 2 * reach):
                    c[j] -= np.int32(row[j] == row[j])
        m[:] = 0
        for bo in range(-radius, radius + 1):
            cq = c[reach + bo * dilation:reach + bo * dilation + W]
            for j in range(W):
                m[j] += cq[j]
        drow = Dp[i, L:L + W]
        orow = out[i]
        for j in range(W):
            d = drow[j]
            mm = m[j] - 1
            if d != d or mm <= 0:
                orow[j] = zero
            elif count_centre:
                orow[j] = (np.float32(votes[j]) + one) / (np.float32(mm) + one)
            else:
                orow[j] = np.float32(votes[j]) / np.float32(mm)


_VF = "<16 x float>"
_VH = "<16 x i16>"
_ATTRS = ('attributes #0 = { nounwind "min-legal-vector-width"="512" "prefer-vector-width"="512" }\n'
          "declare <16 x float> @llvm.fabs.v16f32(<16 x float>)\n")


class _IR:
    """Tiny helper for writing SSA text: ``e(expr)`` returns a fresh register holding it."""

    def __init__(self):
        self.lines = []
        self.n = 0

    def e(self, expr):
        self.n += 1
        r = f"%v{self.n}"
        self.lines.append(f"  {r} = {expr}")
        return r

    def raw(self, line):
        self.lines.append(line)


def _splat(ir, scalar):
    v = ir.e(f"insertelement {_VF} poison, float {scalar}, i32 0")
    return ir.e(f"shufflevector {_VF} {v}, {_VF} poison, <16 x i32> zeroinitializer")


def _row_loops_head(ir, args):
    """Common prologue: loops i in [r0, r1) (block 'row') and t in [0, ntiles) (block 'tile')."""
    ir.raw(f"define void @kernel({args}) #0 {{")
    ir.raw("entry:")


def ir_gamma(offsets):
    """LLVM IR of ``kernel(R, D, Wp, r0, r1, nt, rowsR, rowsD)``: for each row i in [r0, r1)
    and each pixel p of its ``nt`` 16-pixel tiles, the float32 sum over ``offsets`` (forward
    (di, dj) list, in this order) of ``x if x > 0 else 0``, x = |R(p) - R(p + o)| (the same for
    D), then the float64 sum of these per-pixel sums in column order, written to
    ``rowsR[i]`` / ``rowsD[i]``. ``R``/``D``: NaN-padded (``simd_prep``); the padding
    pixels of the last tile add +0. The row sum is a sequential scalar chain that runs in the
    shadow of the vector work (out-of-order execution)."""
    L = SIMD_PAD
    rows = sorted({a for a, _ in offsets} | {0})
    ir = _IR()
    _row_loops_head(ir, "ptr noalias %R, ptr noalias %D, i64 %Wp, i64 %r0, i64 %r1, i64 %nt, "
                        "ptr noalias %rowsR, ptr noalias %rowsD")
    ir.raw("  br label %row")
    ir.raw("row:")
    ir.raw("  %i = phi i64 [%r0, %entry], [%inext, %rowend]")
    ir.raw("  %ic = icmp slt i64 %i, %r1")
    ir.raw("  br i1 %ic, label %rowbody, label %exit")
    ir.raw("rowbody:")
    base = {}
    for a in rows:
        ia = ir.e(f"add i64 %i, {a}")
        m = ir.e(f"mul i64 {ia}, %Wp")
        k = ir.e(f"add i64 {m}, {L}")
        base[a] = (ir.e(f"getelementptr float, ptr %R, i64 {k}"), ir.e(f"getelementptr float, ptr %D, i64 {k}"))
    ir.raw("  br label %tile")
    ir.raw("tile:")
    ir.raw("  %t = phi i64 [0, %rowbody], [%tnext, %tilebody]")
    ir.raw("  %sumR = phi double [0.0, %rowbody], [%sumR2, %tilebody]")
    ir.raw("  %sumD = phi double [0.0, %rowbody], [%sumD2, %tilebody]")
    ir.raw("  %tc = icmp slt i64 %t, %nt")
    ir.raw("  br i1 %tc, label %tilebody, label %rowend")
    ir.raw("tilebody:")
    j = ir.e("shl i64 %t, 4")
    pr = ir.e(f"load {_VF}, ptr {ir.e(f'getelementptr float, ptr {base[0][0]}, i64 {j}')}, align 4")
    pd = ir.e(f"load {_VF}, ptr {ir.e(f'getelementptr float, ptr {base[0][1]}, i64 {j}')}, align 4")
    sR = "zeroinitializer"
    sD = "zeroinitializer"
    for a, b in offsets:
        jb = ir.e(f"add i64 {j}, {b}")
        qr = ir.e(f"load {_VF}, ptr {ir.e(f'getelementptr float, ptr {base[a][0]}, i64 {jb}')}, align 4")
        qd = ir.e(f"load {_VF}, ptr {ir.e(f'getelementptr float, ptr {base[a][1]}, i64 {jb}')}, align 4")
        for p, q, which in ((pr, qr, "R"), (pd, qd, "D")):
            x = ir.e(f"call {_VF} @llvm.fabs.v16f32({_VF} {ir.e(f'fsub {_VF} {p}, {q}')})")
            c = ir.e(f"fcmp ogt {_VF} {x}, zeroinitializer")
            y = ir.e(f"select <16 x i1> {c}, {_VF} {x}, {_VF} zeroinitializer")
            if which == "R":
                sR = ir.e(f"fadd {_VF} {sR}, {y}")
            else:
                sD = ir.e(f"fadd {_VF} {sD}, {y}")
    tot = {}
    for name, vec in (("R", sR), ("D", sD)):
        acc = f"%sum{name}"
        for lane in range(SIMD_LANES):
            x = ir.e(f"fpext float {ir.e(f'extractelement {_VF} {vec}, i32 {lane}')} to double")
            acc = ir.e(f"fadd double {acc}, {x}")
        tot[name] = acc
    ir.raw("  %tnext = add i64 %t, 1")
    ir.raw("  br label %tile")
    ir.raw("rowend:")
    ir.raw(f"  %pRi = getelementptr double, ptr %rowsR, i64 %i")
    ir.raw(f"  %pDi = getelementptr double, ptr %rowsD, i64 %i")
    ir.raw("  store double %sumR, ptr %pRi, align 8")
    ir.raw("  store double %sumD, ptr %pDi, align 8")
    ir.raw("  %inext = add i64 %i, 1")
    ir.raw("  br label %row")
    ir.raw("exit:")
    ir.raw("  ret void")
    ir.raw("}")
    text = "\n".join(ir.lines).replace("%sumR2", tot["R"]).replace("%sumD2", tot["D"])
    return text + "\n" + _ATTRS


def _ir_vote(ir, pr, pd, qr, qd, th, printed):
    """<16 x i1> vote of the pairs (p, q): ``_paper_vote`` on 16 lanes, written as
    ``rc & ~(bad1 | bad2)`` (for non-NaN values ``a > t | b <= u`` is ``~(a <= t & b > u)``;
    a NaN difference makes ``rc`` false in both forms), which maps to masked compares."""
    glo, ghi, mild, jump = th
    dr = ir.e(f"fsub {_VF} {pr}, {qr}")
    dd = ir.e(f"fsub {_VF} {pd}, {qd}")
    rc = ir.e(f"fcmp oge {_VF} {ir.e(f'fmul {_VF} {dr}, {dd}')}, zeroinitializer")
    adr = ir.e(f"call {_VF} @llvm.fabs.v16f32({_VF} {dr})")
    add = ir.e(f"call {_VF} @llvm.fabs.v16f32({_VF} {dd})")
    if printed:  # rc & (|dR| < g_hi | |dD| <= jump) & (|dR| > g_lo | |dD| >= mild)
        c = (("oge", ghi, "ogt", jump), ("ole", glo, "olt", mild))
    else:  # rc & (|dR| > g_lo | |dD| <= mild) & (|dR| < g_hi | |dD| >= jump)
        c = (("ole", glo, "ogt", mild), ("oge", ghi, "olt", jump))
    bad = []
    for ca, ta, cb, tb in c:
        x = ir.e(f"fcmp {ca} {_VF} {adr}, {ta}")
        y = ir.e(f"fcmp {cb} {_VF} {add}, {tb}")
        bad.append(ir.e(f"and <16 x i1> {x}, {y}"))
    nb = ir.e(f"xor <16 x i1> {ir.e(f'or <16 x i1> {bad[0]}, {bad[1]}')}, "
              "<i1 true, i1 true, i1 true, i1 true, i1 true, i1 true, i1 true, i1 true, "
              "i1 true, i1 true, i1 true, i1 true, i1 true, i1 true, i1 true, i1 true>")
    return ir.e(f"and <16 x i1> {rc}, {nb}")


_CMP = {"ole": 18, "olt": 17, "oge": 29, "ogt": 30}  # _CMP_*_OQ predicates of vcmpps
_ALL16 = "<" + ", ".join(["i1 true"] * 16) + ">"


def _ir_vote_avx512(ir, pr, pd, qr, qd, th, printed):
    """As :func:`_ir_vote`, with AVX-512 masked compares spelled out
    (``llvm.x86.avx512.mask.cmp.ps.512``: the mask input ANDs for free):
    ``bad1 = cmp(|dD|){cmp(|dR|)}``, ``bad2`` likewise, ``v = cmp(dR·dD >= 0) & ~(bad1 | bad2)``."""
    glo, ghi, mild, jump = th
    dr = ir.e(f"fsub {_VF} {pr}, {qr}")
    dd = ir.e(f"fsub {_VF} {pd}, {qd}")
    prod = ir.e(f"fmul {_VF} {dr}, {dd}")
    adr = ir.e(f"call {_VF} @llvm.fabs.v16f32({_VF} {dr})")
    add = ir.e(f"call {_VF} @llvm.fabs.v16f32({_VF} {dd})")
    if printed:
        c = (("oge", ghi, "ogt", jump), ("ole", glo, "olt", mild))
    else:
        c = (("ole", glo, "ogt", mild), ("oge", ghi, "olt", jump))

    def cmp(x, t, pred, mask):
        return ir.e(f"call <16 x i1> @llvm.x86.avx512.mask.cmp.ps.512({_VF} {x}, {_VF} {t}, "
                    f"i32 {_CMP[pred]}, <16 x i1> {mask}, i32 4)")

    bad = [cmp(add, tb, cb, cmp(adr, ta, ca, _ALL16)) for ca, ta, cb, tb in c]
    good = ir.e(f"xor <16 x i1> {ir.e(f'or <16 x i1> {bad[0]}, {bad[1]}')}, {_ALL16}")
    return cmp(prod, "zeroinitializer", "oge", good)


def _ir_masked_inc(ir, acc, mask, ty, nl):
    """``acc + 1`` where ``mask`` (``<nl x i1>``), as one masked ``vpsubw acc, -1`` (inline asm:
    LLVM would otherwise materialise the mask as a vector and subtract, two operations)."""
    return ir.e(f'call {ty} asm "vpsubw $2, $1, $0 {{$3}}", "=v,v,v,^Yk,0"'
                f"({ty} {acc}, {ty} <{', '.join(['i16 -1'] * nl)}>, <{nl} x i1> {mask}, {ty} {acc})")


def _ir_count(ir, acc, v):
    """``acc + v`` for a <16 x i1> vote (a masked add)."""
    inc = ir.e(f"add {_VH} {acc}, <i16 1, i16 1, i16 1, i16 1, i16 1, i16 1, i16 1, i16 1, "
               "i16 1, i16 1, i16 1, i16 1, i16 1, i16 1, i16 1, i16 1>")
    return ir.e(f"select <16 x i1> {v}, {_VH} {inc}, {_VH} {acc}")


_VW = "<32 x i16>"
#: horizontal reach the vote kernel's 32-lane windows allow (tile of 16 + 8 lanes each side)
SIMD_VOTE_REACH = 8


def ir_votes(offsets, printed, avx512=None):
    """LLVM IR of ``kernel(R, D, Wp, r0, r1, nt, buf, Wb, g_lo, g_hi, mild, jump)``: votes of
    the paper variant (uniform weights) for rows [r0, r1) into the block's private uint16
    buffer ``buf`` (row ``i - r0`` at ``buf + (i - r0) * Wb``, column ``SIMD_PAD + j``).

    Each forward pair (p, p + (a, b)) is evaluated once (votes are symmetric) for a tile of 16
    pixels p; its 16-bit vote mask is added to p's counts (a register) and, shifted by
    ``8 + b`` lanes, to a 32-lane uint16 window of row i + a covering columns
    [j - 8, j + 24) (a register per a; masked adds). After the tile, each window is added to
    the buffer once (read-modify-write of 64 bytes per row; consecutive tiles' windows overlap
    by 16 lanes, far apart in time). Integer counts: the same numbers as the NumPy reference.
    Needs |dj| <= ``SIMD_VOTE_REACH``. ``avx512`` (default: the host has AVX-512 F/BW/VL):
    spell the compares and counts with AVX-512 masked instructions (fewer operations than LLVM
    picks); otherwise portable IR (same results)."""
    if avx512 is None:
        avx512 = host_has_avx512()
    vote = _ir_vote_avx512 if avx512 else _ir_vote
    L = SIMD_PAD
    ir = _IR()
    _row_loops_head(ir, "ptr noalias %R, ptr noalias %D, i64 %Wp, i64 %r0, i64 %r1, i64 %nt, "
                        "ptr noalias %buf, i64 %Wb, float %glo, float %ghi, float %mild, float %jump")
    th = (_splat(ir, "%glo"), _splat(ir, "%ghi"), _splat(ir, "%mild"), _splat(ir, "%jump"))
    ir.raw("  br label %row")
    ir.raw("row:")
    ir.raw("  %i = phi i64 [%r0, %entry], [%inext, %rowend]")
    ir.raw("  %ic = icmp slt i64 %i, %r1")
    ir.raw("  br i1 %ic, label %rowbody, label %exit")
    ir.raw("rowbody:")
    rows = sorted({a for a, _ in offsets} | {0})
    base, bbase = {}, {}
    li = ir.e("sub i64 %i, %r0")
    for a in rows:
        ia = ir.e(f"add i64 %i, {a}")
        k = ir.e(f"add i64 {ir.e(f'mul i64 {ia}, %Wp')}, {L}")
        base[a] = (ir.e(f"getelementptr float, ptr %R, i64 {k}"), ir.e(f"getelementptr float, ptr %D, i64 {k}"))
        la = ir.e(f"add i64 {li}, {a}")
        kb = ir.e(f"add i64 {ir.e(f'mul i64 {la}, %Wb')}, {L - 8}")
        bbase[a] = ir.e(f"getelementptr i16, ptr %buf, i64 {kb}")
    ir.raw("  br label %tile")
    ir.raw("tile:")
    ir.raw("  %t = phi i64 [0, %rowbody], [%tnext, %tilebody]")
    ir.raw("  %tc = icmp slt i64 %t, %nt")
    ir.raw("  br i1 %tc, label %tilebody, label %rowend")
    ir.raw("tilebody:")
    j = ir.e("shl i64 %t, 4")

    def ld(ptr, off):
        jj = ir.e(f"add i64 {j}, {off}") if off else j
        return ir.e(f"load {_VF}, ptr {ir.e(f'getelementptr float, ptr {ptr}, i64 {jj}')}, align 4")

    ones16 = "<" + ", ".join(["i16 1"] * 16) + ">"
    ones32 = "<" + ", ".join(["i16 1"] * 32) + ">"
    pr, pd = ld(base[0][0], 0), ld(base[0][1], 0)
    acc = "zeroinitializer"
    win = {a: "zeroinitializer" for a in rows}
    for a, b in offsets:
        v = vote(ir, pr, pd, ld(base[a][0], b), ld(base[a][1], b), th, printed)
        m = ir.e(f"zext i16 {ir.e(f'bitcast <16 x i1> {v} to i16')} to i32")
        mk = ir.e(f"bitcast i32 {ir.e(f'shl i32 {m}, {8 + b}')} to <32 x i1>")
        w = win[a]
        if avx512:
            acc = _ir_masked_inc(ir, acc, v, _VH, 16)
            win[a] = _ir_masked_inc(ir, w, mk, _VW, 32)
            continue
        inc = ir.e(f"add {_VH} {acc}, {ones16}")
        acc = ir.e(f"select <16 x i1> {v}, {_VH} {inc}, {_VH} {acc}")
        winc = ir.e(f"add {_VW} {w}, {ones32}")
        win[a] = ir.e(f"select <32 x i1> {mk}, {_VW} {winc}, {_VW} {w}")
    lanes = ", ".join(f"i32 {16 + (k - 8) if 8 <= k < 24 else 0}" for k in range(32))
    pw = ir.e(f"shufflevector {_VH} zeroinitializer, {_VH} {acc}, <32 x i32> <{lanes}>")
    win[0] = ir.e(f"add {_VW} {win[0]}, {pw}")
    for a in rows:
        qp = ir.e(f"getelementptr i16, ptr {bbase[a]}, i64 {j}")
        old = ir.e(f"load {_VW}, ptr {qp}, align 2")
        ir.raw(f"  store {_VW} {ir.e(f'add {_VW} {old}, {win[a]}')}, ptr {qp}, align 2")
    ir.raw("  %tnext = add i64 %t, 1")
    ir.raw("  br label %tile")
    ir.raw("rowend:")
    ir.raw("  %inext = add i64 %i, 1")
    ir.raw("  br label %row")
    ir.raw("exit:")
    ir.raw("  ret void")
    ir.raw("}")
    decl = ("declare <16 x i1> @llvm.x86.avx512.mask.cmp.ps.512(<16 x float>, <16 x float>, i32, "
            "<16 x i1>, i32)\n") if avx512 else ""
    return "\n".join(ir.lines) + "\n" + _ATTRS + decl


def host_has_avx512() -> bool:
    """True when LLVM reports AVX-512 F, BW and VL for this CPU (the masked-instruction path)."""
    import llvmlite.binding as llvm

    f = llvm.get_host_cpu_features()
    return all(f.get(k, False) for k in ("avx512f", "avx512bw", "avx512vl"))


_SIMD_CACHE = {}
_SIMD_LOCK = __import__("threading").Lock()


def _target_machine():
    import llvmlite.binding as llvm

    llvm.initialize_native_target()
    llvm.initialize_native_asmprinter()
    llvm.initialize_native_asmparser()  # inline asm (masked vpsubw)
    target = llvm.Target.from_triple(llvm.get_process_triple())
    return target.create_target_machine(cpu=llvm.get_host_cpu_name(),
                                        features=llvm.get_host_cpu_features().flatten(),
                                        opt=3, codemodel="jitdefault")


def simd_kernel(kind, offsets, printed=False):
    """(ctypes function, assembly text) of the compiled ``ir_gamma`` / ``ir_votes`` kernel for
    these offsets (tuples), compiled once per process (a few hundred ms) and cached."""
    key = (kind, tuple(offsets), bool(printed))
    with _SIMD_LOCK:
        hit = _SIMD_CACHE.get(key)
        if hit is not None:
            return hit[0], hit[1]
        import ctypes

        import llvmlite.binding as llvm

        if kind == "gamma":
            text = ir_gamma(list(offsets))
        else:
            text = ir_votes(list(offsets), printed, avx512=False if kind == "votes-portable" else None)
        tm = _target_machine()
        mod = llvm.parse_assembly(text)
        mod.triple = tm.triple
        mod.data_layout = str(tm.target_data)
        mod.verify()
        pto = llvm.create_pipeline_tuning_options(speed_level=3)
        pb = llvm.create_pass_builder(tm, pto)
        pb.getModulePassManager().run(mod, pb)
        asm = tm.emit_assembly(mod)
        ee = llvm.create_mcjit_compiler(mod, tm)
        ee.finalize_object()
        addr = ee.get_function_address("kernel")
        P, I, F = ctypes.c_void_p, ctypes.c_int64, ctypes.c_float
        if kind == "gamma":
            proto = ctypes.CFUNCTYPE(None, P, P, I, I, I, I, P, P)
        else:
            proto = ctypes.CFUNCTYPE(None, P, P, I, I, I, I, P, I, F, F, F, F)
        fn = proto(addr)
        hit = (fn, asm, ee, mod)  # keep the engine alive
        _SIMD_CACHE[key] = hit
        return hit[0], hit[1]


_POOL = {}


def _pool(n):
    from concurrent.futures import ThreadPoolExecutor

    p = _POOL.get(n)
    if p is None:
        p = _POOL[n] = ThreadPoolExecutor(max_workers=n, thread_name_prefix="ddcv-simd")
    return p


def _run_blocks(jobs, nthreads):
    if nthreads <= 1 or len(jobs) <= 1:
        for j in jobs:
            j()
        return
    for f in [_pool(nthreads).submit(j) for j in jobs]:
        f.result()


def simd_layout(H, W):
    """(ntiles, Wp): 16-pixel tiles per row and the padded row length of the NaN-padded maps."""
    nt = -(-W // SIMD_LANES)
    return nt, SIMD_PAD + nt * SIMD_LANES + SIMD_PAD


def simd_prep(D, R, negate, pad_rows, nthreads, nblocks):
    """NaN-padded float32 copies (Dp, Rp) of D and R (``prep_paper_padded_rows``) in row blocks
    on the thread pool."""
    H, W = D.shape
    _, Wp = simd_layout(H, W)
    Dp = np.empty((H + pad_rows, Wp), np.float32)
    Rp = np.empty((H + pad_rows, Wp), np.float32)
    n = H + pad_rows
    rows_per = -(-n // nblocks)
    jobs = [lambda r0=r0: prep_paper_padded_rows(D, R, negate, Dp, Rp, r0, min(n, r0 + rows_per), SIMD_PAD)
            for r0 in range(0, n, rows_per)]
    _run_blocks(jobs, nthreads)
    return Dp, Rp


def simd_merge(buf, rows_per, Dp, H, W, radius, dilation, count_centre, nthreads, nblocks):
    """C (float32 (H, W)) from the vote buffers (``merge_votes_rows``) on the thread pool."""
    out = np.empty((H, W), np.float32)
    rp = -(-H // nblocks)
    jobs = [lambda r0=r0: merge_votes_rows(buf, rows_per, SIMD_PAD, Dp, H, W, radius, dilation,
                                           count_centre, out, r0, min(H, r0 + rp))
            for r0 in range(0, H, rp)]
    _run_blocks(jobs, nthreads)
    return out


def simd_gamma(Dp, Rp, H, offsets, nthreads, nblocks):
    """Per-row float64 gamma sums (rowsR, rowsD) of the NaN-padded maps (``ir_gamma``)."""
    fn, _ = simd_kernel("gamma", offsets)
    Wp = Dp.shape[1]
    nt = (Wp - 2 * SIMD_PAD) // SIMD_LANES
    rowsR = np.zeros(H, np.float64)
    rowsD = np.zeros(H, np.float64)
    rows_per = -(-H // nblocks)
    pR, pD, po, qo = Rp.ctypes.data, Dp.ctypes.data, rowsR.ctypes.data, rowsD.ctypes.data
    jobs = [lambda r0=r0: fn(pR, pD, Wp, r0, min(H, r0 + rows_per), nt, po, qo)
            for r0 in range(0, H, rows_per)]
    _run_blocks(jobs, nthreads)
    return rowsR, rowsD


def simd_votes(Dp, Rp, H, offsets, th, printed, nthreads, nblocks, kind="votes"):
    """Vote buffers (nb, rows_per + max di, Wp) uint16 and rows_per (``ir_votes``); merged by
    ``simd_merge``."""
    fn, _ = simd_kernel(kind, offsets, printed)
    Wp = Dp.shape[1]
    nt = (Wp - 2 * SIMD_PAD) // SIMD_LANES
    maxdi = max(a for a, _ in offsets)
    rows_per = -(-H // nblocks)
    nb = -(-H // rows_per)
    buf = np.zeros((nb, rows_per + maxdi, Wp), np.uint16)
    pR, pD = Rp.ctypes.data, Dp.ctypes.data
    g_lo, g_hi, mild, jump = (float(x) for x in th)
    jobs = [lambda b=b: fn(pR, pD, Wp, b * rows_per, min(H, (b + 1) * rows_per), nt,
                           buf[b].ctypes.data, Wp, g_lo, g_hi, mild, jump) for b in range(nb)]
    _run_blocks(jobs, nthreads)
    return buf, rows_per


# --------------------------------------------------------------------------------------------
# reference variant: left-right step (fused warp + difference)
# --------------------------------------------------------------------------------------------
@njit(inline="always")
def _lr_clean(x):
    """``max(nan_to_num(x, nan=0, posinf=0, neginf=0), 0)`` as NumPy computes it (float64)."""
    if not np.isfinite(x):
        return 0.0
    return x if x >= 0.0 else 0.0


@njit(parallel=True, cache=True)
def lr_warp_diff(DLw, DR, DL32):
    """``|warp(D_R) - D_L|`` (float32 (H, W)) and the valid-left mask, fused: the authors'
    bilinear warp ``x - D_L·(W-1)/W`` (zero outside) in float64 exactly as
    ``ddcv.warp_right_to_left`` computes it (same operations in the same order), cast to
    float32, minus D_L (float32; 0 where not valid = finite and > 0). ``DLw``/``DR`` float32
    or float64 (converted to float64 per pixel, as NumPy's ``asarray(.., float64)``)."""
    H, W = DLw.shape
    diff = np.empty((H, W), np.float32)
    valid = np.empty((H, W), np.bool_)
    c = (W - 1) / W
    for i in prange(H):
        for j in range(W):
            dl = _lr_clean(np.float64(DLw[i, j]))
            xs = np.float64(j) - dl * c
            x0f = np.floor(xs)
            a = xs - x0f
            x0 = np.int64(x0f)
            x1 = x0 + 1
            s0 = _lr_clean(np.float64(DR[i, x0])) if (x0 >= 0 and x0 <= W - 1) else 0.0
            s1 = _lr_clean(np.float64(DR[i, x1])) if (x1 >= 0 and x1 <= W - 1) else 0.0
            w = np.float32(s0 * (1 - a) + s1 * a)
            d32 = DL32[i, j]
            ok = np.isfinite(d32) and d32 > np.float32(0.0)
            valid[i, j] = ok
            diff[i, j] = abs(w - (d32 if ok else np.float32(0.0)))
    return diff, valid


@njit(cache=True)
def nonneg_hist(bits, valid):
    """Pass 1 of an exact radix selection over the valid entries of a non-negative float32 map
    given as its uint32 bit patterns (monotonic in the value for +0..+inf): a histogram of the
    top 16 bits, the number of valid entries and whether any is NaN."""
    hist = np.zeros(65536, np.int64)
    n = 0
    nan = False
    b = bits.ravel()
    v = valid.ravel()
    for k in range(b.size):
        if v[k]:
            x = b[k]
            n += 1
            if x > np.uint32(0x7F800000):
                nan = True
            else:
                hist[x >> np.uint32(16)] += 1
    return hist, n, nan


@njit(cache=True)
def nonneg_select(bits, valid, hist, lo, hi):
    """Pass 2: the values of rank ``lo`` and ``hi`` (0-based, ``lo <= hi``) among the valid
    entries, exactly (the entries of the two histogram bins holding these ranks are gathered
    and sorted). Returns the two uint32 bit patterns."""
    cum = 0
    blo = -1
    bhi = -1
    base_lo = 0
    for k in range(65536):
        c = hist[k]
        if blo < 0 and cum + c > lo:
            blo = k
            base_lo = cum
        if cum + c > hi:
            bhi = k
            break
        cum += c
    b = bits.ravel()
    v = valid.ravel()
    m = 0
    for k in range(blo, bhi + 1):
        m += hist[k]
    sel = np.empty(m, np.uint32)
    t = 0
    for k in range(b.size):
        if v[k]:
            x = b[k]
            top = np.int64(x >> np.uint32(16))
            if top >= blo and top <= bhi:
                sel[t] = x
                t += 1
    sel.sort()
    return sel[lo - base_lo], sel[hi - base_lo]
