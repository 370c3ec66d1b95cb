"""Compiled (numba) kernels for DDCV; the plain NumPy reference is :mod:`.reference`.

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

Kernels are compiled lazily on first use and cached on disk (``cache=True``). The
auto-vectorised kernels (``gamma_rows_pairs``, ``paper_conf_sym``) are the portable backend
``numba-auto`` (any CPU numba supports, ARM included) and serve the options outside the
explicit-SIMD kernels' envelope (:mod:`.irgen`); ``prep_paper_padded_rows`` and
``merge_votes_rows`` are the SIMD pipeline's first and last passes (:mod:`.runtime`).
Units: disparities in pixels, R relative inverse depth, as in :mod:`confbench.methods.ddcv`.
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
    ``wq`` (int32, weight · 2**shift rounded, see ``params.ref_weights_int``); against-votes are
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


# --------------------------------------------------------------------------------------------
# helpers of the explicit-SIMD pipeline (``runtime``): NaN-padded prep and the vote merge, one
# row range per call (``nogil``: the runtime's thread pool runs them in parallel)
# --------------------------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def prep_paper_padded_rows(D, R, negate, Dp, Rp, r0, r1, pad_left):
    """Rows [r0, r1) of the NaN-padded float32 copies ``Dp``/``Rp`` ((H + pad rows, Wp)): the
    image at columns [pad_left, pad_left + W), NaN wherever D or R is not finite (as
    ``prep_paper``) and in the padding (rows >= H too); R negated if ``negate``. Branch-free
    per pixel (finite iff ``x - x == 0``; the negation a multiply by -1, exact for every value
    kept), so the loop vectorises."""
    H, W = D.shape
    nan = np.float32(np.nan)
    zero = np.float32(0.0)
    sg = np.float32(-1.0) if negate else np.float32(1.0)
    for i in range(r0, r1):
        dr = Dp[i]
        rr = Rp[i]
        if i >= H:
            dr[:] = nan
            rr[:] = nan
            continue
        dr[:pad_left] = nan
        rr[:pad_left] = nan
        dr[pad_left + W:] = nan
        rr[pad_left + W:] = nan
        drow = D[i]
        rrow = R[i]
        do = dr[pad_left:pad_left + W]
        ro = rr[pad_left:pad_left + W]
        for j in range(W):
            d = np.float32(drow[j])
            r = np.float32(rrow[j]) * sg
            ok = ((d - d) == zero) & ((r - r) == zero)
            do[j] = d if ok else nan
            ro[j] = r if ok else nan


@njit(cache=True, nogil=True, error_model="numpy")
def merge_votes_rows(buf, rows_per, pad_left, Dp, H, W, radius, dilation, count_centre, out, r0, r1):
    """Rows [r0, r1) of ``C``: sum the row blocks' uint16 vote buffers (see ``irgen.ir_votes``), count
    the valid neighbours ``m`` (separable: valid pixels (i + a·dil, j) summed over a, then over
    b) and write ``C = votes / m`` exactly as ``paper_conf_sym`` does (float32 division of exact
    integers; ``(votes + 1) / (m + 1)`` with ``count_centre``; 0 for an invalid centre or no
    valid neighbour). ``Dp``: the NaN-padded disparity. Branch-free per pixel (the quotient
    computed everywhere and selected; ``error_model="numpy"``: a float division by 0 gives inf /
    NaN, discarded by the select, instead of a Python exception check), so the loops vectorise:
    about 2x faster than the branching form on a 2 GHz Skylake-SP core (2.5 vs 5.3 ns/px)."""
    nb, BR, Wb = buf.shape
    one = np.float32(1.0)
    zero = np.float32(0.0)
    L = pad_left
    reach = radius * dilation
    cc = one if count_centre else zero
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
            q = (np.float32(votes[j]) + cc) / (np.float32(mm) + cc)  # x + 0 = x: exact
            orow[j] = q if (d == d) & (mm > 0) else zero


@njit(cache=True, nogil=True)
def col_counts(Dp, centre, radius, c):
    """``c[col]`` (int32, one per padded column) = number of valid pixels (D not NaN) in rows
    ``centre - radius .. centre + radius`` of the NaN-padded ``Dp`` that exist (rows < 0
    count as none): the vertical count the fused vote kernel slides down (``irgen``)."""
    n, Wp = Dp.shape
    for j in range(Wp):
        c[j] = 0
    for a in range(-radius, radius + 1):
        iv = centre + a
        if iv < 0 or iv >= n:
            continue
        row = Dp[iv]
        for j in range(Wp):
            c[j] += np.int32(row[j] == row[j])


@njit(cache=True, nogil=True)
def ref_prep_simd_rows(D, R, negate, Do, Ro, Dg, Rg, Dp, Rp, r0, r1, pad_left, dil, seg):
    """Image rows [r0, r1) of the explicit-SIMD reference pipeline's prepared maps, in one pass:
    ``Do``/``Ro`` (H, W) as ``prep_ref`` (D NaN where non-finite or <= 0, R NaN where
    non-finite); ``Dg``/``Rg`` (H + 2, Wg) the gamma kernel's edge-replicated copies of D0 (the
    prepared D with 0 for NaN) and R: image pixel (i, j) at (i + 1, j + 1), row 0 / H + 1 and
    column 0 / W + 1 replicating the image edge, 0 beyond; ``Dp``/``Rp`` (H + maxdi, Wq) the
    column-permuted NaN-padded copies (image column j at ``pad_left + (j % dil)·seg + j // dil``,
    each residue class modulo the dilation contiguous, NaN elsewhere and in the rows >= H,
    written with the last image row), the against-vote and weight-sum kernels' input."""
    H, W = D.shape
    n, Wp = Dp.shape
    Wg = Dg.shape[1]
    nan = np.float32(np.nan)
    zero = np.float32(0.0)
    for i in range(r0, r1):
        dg = Dg[i + 1]
        rg = Rg[i + 1]
        for j in range(W):
            d = np.float32(D[i, j])
            r = np.float32(R[i, j])
            if negate:
                r = -r
            ok = np.isfinite(d) and d > zero
            d = d if ok else nan
            r = r if np.isfinite(r) else nan
            Do[i, j] = d
            Ro[i, j] = r
            dg[j + 1] = d if ok else zero
            rg[j + 1] = r
        dg[0] = dg[1]
        rg[0] = rg[1]
        dg[W + 1] = dg[W]
        rg[W + 1] = rg[W]
        for j in range(W + 2, Wg):
            dg[j] = zero
            rg[j] = zero
        if i == 0:
            Dg[0] = dg
            Rg[0] = rg
        if i == H - 1:
            Dg[H + 1] = dg
            Rg[H + 1] = rg
        last = n if i == H - 1 else i + 1
        for k in range(i, last):
            dr = Dp[k]
            rr = Rp[k]
            for j in range(Wp):
                dr[j] = nan
                rr[j] = nan
        dq = Do[i]
        rq = Ro[i]
        dr = Dp[i]
        rr = Rp[i]
        for c in range(dil):
            k0 = pad_left + c * seg
            for q in range((W - c + dil - 1) // dil):
                dr[k0 + q] = dq[q * dil + c]
                rr[k0 + q] = rq[q * dil + c]


@njit(cache=True, nogil=True)
def ref_merge_rows(buf, rows_per, pad_left, dil, seg, D, R, den, scale, out, r0, r1):
    """Rows [r0, r1) of the reference variant's ``C = 1 − num·scale / den`` from the int32
    against-weight buffers of the column-permuted kernel (blocks summed as in
    ``ref_conf_sym``, exact integers), float32; invalid centre (D or R NaN) or den <= 0 → 0.
    ``D``/``R``: the prepared maps (image layout); ``den``: the weight sums, column-permuted."""
    nb, BR, Wb = buf.shape
    H, W = D.shape
    zero = np.float32(0.0)
    num = np.empty(Wb, np.int32)
    for i in range(r0, r1):
        b = i // rows_per
        own = buf[b, i - b * rows_per]
        for k in range(Wb):
            num[k] = own[k]
        bb = b - 1
        while bb >= 0 and i - bb * rows_per < BR:
            prev = buf[bb, i - bb * rows_per]
            for k in range(Wb):
                num[k] += prev[k]
            bb -= 1
        drow, rrow, dn, orow = D[i], R[i], den[i], out[i]
        for r in range(dil):
            k0 = pad_left + r * seg
            for q in range((W - r + dil - 1) // dil):
                j = q * dil + r
                if drow[j] != drow[j] or rrow[j] != rrow[j] or dn[k0 + q] <= 0.0:
                    orow[j] = zero
                else:
                    orow[j] = np.float32(1.0 - (np.float64(num[k0 + q]) * scale) / dn[k0 + q])


# --------------------------------------------------------------------------------------------
# reference variant: left-right step (fused warp + difference)
# --------------------------------------------------------------------------------------------
@njit(inline="always")
def _lr_clean(x):
    """``max(nan_to_num(x, nan=0, posinf=0, neginf=0), 0)`` as NumPy computes it (float64)."""
    if not np.isfinite(x):
        return 0.0
    return x if x >= 0.0 else 0.0


@njit(inline="always")
def _lr_px(DLw, DR, DL32, diff, valid, i, j, c):
    W = DLw.shape[1]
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


@njit(parallel=True, cache=True)
def lr_warp_diff(DLw, DR, DL32):
    """``|warp(D_R) - D_L|`` (float32 (H, W)) and the valid-left mask, fused: the authors'
    bilinear warp ``x - D_L·(W-1)/W`` (zero outside) in float64 exactly as
    ``reference.warp_right_to_left`` computes it (same operations in the same order), cast to
    float32, minus D_L (float32; 0 where not valid = finite and > 0). ``DLw``/``DR`` float32
    or float64 (converted to float64 per pixel, as NumPy's ``asarray(.., float64)``)."""
    H, W = DLw.shape
    diff = np.empty((H, W), np.float32)
    valid = np.empty((H, W), np.bool_)
    c = (W - 1) / W
    for i in prange(H):
        for j in range(W):
            _lr_px(DLw, DR, DL32, diff, valid, i, j, c)
    return diff, valid


@njit(cache=True, nogil=True)
def lr_warp_diff_rows(DLw, DR, DL32, diff, valid, r0, r1):
    """Rows [r0, r1) of ``lr_warp_diff`` into ``diff``/``valid`` (for the runtime's pool)."""
    W = DLw.shape[1]
    c = (W - 1) / W
    for i in range(r0, r1):
        for j in range(W):
            _lr_px(DLw, DR, DL32, diff, valid, i, j, c)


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
