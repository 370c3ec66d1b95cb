"""DDCV, the plain NumPy reference: the exact description both compiled backends must equal.

Vectorised per window offset (each offset a pair of array slices), no compiled code. The
paper variant's pairs are taken as ``dR = R(p) - R(q)``, ``dD = D(p) - D(q)`` (float32), the
reference variant's as neighbour minus centre; votes are counted as integers and every float
sum is accumulated per pixel in offset order, rows summed sequentially (``np.cumsum``), so the
compiled kernels can reproduce the same bits. Units: D in pixels, R relative inverse depth;
confidence float32 in [0, 1]. Invalid pixels are NaN in the prepared float32 maps.
"""
from __future__ import annotations

import numpy as np

from .params import PaperSpec, gamma_from_sums, tap_weights, window_offsets

# --------------------------------------------------------------------------------------------
# NumPy reference (plain, vectorised per offset)
# --------------------------------------------------------------------------------------------
def prep_paper(D, R, negate):
    D = np.asarray(D, dtype=np.float32)
    R = np.asarray(R, dtype=np.float32)
    if negate:
        R = -R
    ok = np.isfinite(D) & np.isfinite(R)
    return np.where(ok, D, np.float32(np.nan)), np.where(ok, R, np.float32(np.nan))


def prep_ref(D, R, negate):
    D = np.asarray(D, dtype=np.float32)
    R = np.asarray(R, dtype=np.float32)
    if negate:
        R = -R
    with np.errstate(invalid="ignore"):
        okd = np.isfinite(D) & (D > 0)
    return (np.where(okd, D, np.float32(np.nan)),
            np.where(np.isfinite(R), R, np.float32(np.nan)))


def pair_slices(H, W, di, dj):
    """(p-slice, q-slice) for offset (di, dj): the pixels p with p + (di, dj) inside."""
    i0, i1 = max(0, -di), min(H, H - di)
    j0, j1 = max(0, -dj), min(W, W - dj)
    if i1 <= i0 or j1 <= j0:
        return None
    return (slice(i0, i1), slice(j0, j1)), (slice(i0 + di, i1 + di), slice(j0 + dj, j1 + dj))


def gamma_rows_pairs(D, R, odi, odj):
    H, W = D.shape
    accR = np.zeros((H, W), np.float32)
    accD = np.zeros((H, W), np.float32)
    z = np.float32(0)
    for di, dj in zip(odi.tolist(), odj.tolist()):
        s = pair_slices(H, W, di, dj)
        if s is None:
            continue
        p, q = s
        adr = np.abs(R[p] - R[q])
        add = np.abs(D[p] - D[q])
        with np.errstate(invalid="ignore"):
            accR[p] += np.where(adr > z, adr, z)   # NaN (invalid pair) -> 0
            accD[p] += np.where(add > z, add, z)
    rows = lambda a: np.cumsum(a.astype(np.float64), axis=1)[:, -1]  # sequential per row
    return rows(accR), rows(accD)


def gamma_rows_clamped(D0, R, odi, odj):
    H, W = D0.shape
    g = int(max(np.abs(odi).max(initial=0), np.abs(odj).max(initial=0)))
    Rp = np.pad(R, g, mode="edge")
    Dp = np.pad(D0, g, mode="edge")
    accR = np.zeros((H, W), np.float64)
    accD = np.zeros((H, W), np.float64)
    cnt = np.zeros((H, W), np.int64)
    for di, dj in zip(odi.tolist(), odj.tolist()):
        rq = Rp[g + di:g + di + H, g + dj:g + dj + W]
        dq = Dp[g + di:g + di + H, g + dj:g + dj + W]
        dr = rq - R
        dd = dq - D0
        okr = dr == dr
        accR += np.where(okr, np.abs(dr), np.float32(0)).astype(np.float64)
        cnt += okr
        accD += np.abs(dd).astype(np.float64)
    rows = lambda a: np.cumsum(a, axis=1)[:, -1]
    return rows(accR), rows(accD), cnt.sum(axis=1).astype(np.float64), np.full(H, float(len(odi) * W))


def paper_vote(dr, dd, g_lo, g_hi, mild, jump, printed):
    z = np.float32(0)
    adr, add = np.abs(dr), np.abs(dd)
    rc = (dr * dd) >= z  # the paper's Θ(dR·dD), float32 product
    stable, disc = adr <= g_lo, adr >= g_hi
    if printed:
        vc = (~disc | (add <= jump)) & (~stable | (add >= mild))
    else:
        vc = (~stable | (add <= mild)) & (~disc | (add >= jump))
    return rc & vc


def paper_pairs(D, R, odi, odj, g_lo, g_hi, mild, jump, printed, weights=None):
    """For each in-image offset: slices (p, q) of the pairs, their validity and their vote
    (``ok & F_RC & F_VC``), and the offset's weight (None without ``weights``)."""
    H, W = D.shape
    ws = weights.tolist() if weights is not None else [None] * len(odi)
    for di, dj, w in zip(odi.tolist(), odj.tolist(), ws):
        s = pair_slices(H, W, di, dj)
        if s is None:
            continue
        p, q = s
        dr = R[p] - R[q]
        dd = D[p] - D[q]
        ok = (dr == dr) & (dd == dd)
        yield p, q, ok, ok & paper_vote(dr, dd, g_lo, g_hi, mild, jump, printed), w


def paper_counts(D, R, odi, odj, g_lo, g_hi, mild, jump, printed):
    H, W = D.shape
    votes = np.zeros((H, W), np.int32)
    m = np.zeros((H, W), np.int32)
    for p, q, ok, v, _ in paper_pairs(D, R, odi, odj, g_lo, g_hi, mild, jump, printed):
        votes[p] += v
        votes[q] += v
        m[p] += ok
        m[q] += ok
    return votes, m


def conf_from_counts(D, votes, m, count_centre):
    bad = (D != D) | (m == 0)
    num = votes.astype(np.float32)
    den = m.astype(np.float32)
    if count_centre:
        num, den = num + np.float32(1), den + np.float32(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = num / den
    return np.where(bad, np.float32(0), c).astype(np.float32)


def gather(D, R, tdi, tdj, tw, wc, g_lo, g_hi, mild, jump, printed):
    H, W = D.shape
    den = np.full((H, W), wc, np.float64)
    num = np.full((H, W), wc, np.float64)
    for p, _, ok, good, w in paper_pairs(D, R, tdi, tdj, g_lo, g_hi, mild, jump, printed, tw):
        num[p] += np.where(good, w, 0.0)
        den[p] += np.where(ok, w, 0.0)
    bad = (D != D) | (den == 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = num / den
    return np.where(bad, np.float32(0), c.astype(np.float32)).astype(np.float32)



def ref_den(D, R, w1, radius, dilation):
    H, W = D.shape
    v = ((D == D) & (R == R)).astype(np.float64)
    hs = np.zeros((H, W), np.float64)
    for b in range(-radius, radius + 1):
        s = pair_slices(H, W, 0, b * dilation)
        if s is not None:
            hs[s[0]] += w1[b + radius] * v[s[1]]
    den = np.zeros((H, W), np.float64)
    for a in range(-radius, radius + 1):
        s = pair_slices(H, W, a * dilation, 0)
        if s is not None:
            den[s[0]] += w1[a + radius] * hs[s[1]]
    return den


def ref_conf(D, R, den, odi, odj, wq, scale, t_dir, t_jump, t_stable, flat_px, jump_px):
    H, W = D.shape
    num = np.zeros((H, W), np.int64)
    z = np.float32(0)
    for di, dj, w in zip(odi.tolist(), odj.tolist(), wq.tolist()):
        s = pair_slices(H, W, di, dj)
        if s is None:
            continue
        p, q = s
        dr = R[q] - R[p]
        dd = D[q] - D[p]
        adr, add = np.abs(dr), np.abs(dd)
        with np.errstate(invalid="ignore"):
            bad = ((((dr > t_dir) & (dd < z)) | ((dr < -t_dir) & (dd > z)))
                   | ((adr > t_jump) & (add < flat_px)) | ((adr < t_stable) & (add > jump_px)))
        inc = np.where(bad, np.int64(w), np.int64(0))
        num[p] += inc
        num[q] += inc
    invalid = (D != D) | (R != R) | (den <= 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (1.0 - (num.astype(np.float64) * scale) / den).astype(np.float32)
    return np.where(invalid, np.float32(0), c).astype(np.float32)


def warp_right_to_left(disp_left, disp_right):
    """The authors' ``tensor_warp``: bilinear sample of D_R at ``x − D_L·(W−1)/W``, 0 outside.

    Invalid (NaN / <= 0) disparities count as 0, as in the authors' maps. float32 (H, W).
    """
    DL = np.nan_to_num(np.asarray(disp_left, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    DR = np.nan_to_num(np.asarray(disp_right, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    DL, DR = np.maximum(DL, 0.0), np.maximum(DR, 0.0)
    H, W = DL.shape
    xs = np.arange(W)[None, :] - DL * ((W - 1) / W)
    x0 = np.floor(xs)
    a = xs - x0
    x0 = x0.astype(np.int64)
    rows = np.arange(H)[:, None]

    def sample(x):
        inside = (x >= 0) & (x <= W - 1)
        return np.where(inside, DR[rows, np.clip(x, 0, W - 1)], 0.0)

    return (sample(x0) * (1 - a) + sample(x0 + 1) * a).astype(np.float32)


def paper_confidence(D, R, spec: PaperSpec):
    """The paper variant on the NumPy reference: (conf float32 (H, W), gamma)."""
    D, R = prep_paper(D, R, spec.negate)
    gamma = spec.gamma
    if gamma is None:
        rowsR, rowsD = gamma_rows_pairs(D, R, spec.godi, spec.godj)
        gamma = gamma_from_sums(float(np.sum(rowsR)), float(np.sum(rowsD)))
    g_lo, g_hi, mild, jump = spec.thresholds(gamma)
    if spec.weights == "uniform":
        votes, m = paper_counts(D, R, spec.odi, spec.odj, g_lo, g_hi, mild, jump, spec.printed)
        return conf_from_counts(D, votes, m, spec.count_centre), gamma
    tdi, tdj = window_offsets(spec.radius, spec.dilation)
    tw = tap_weights(spec.radius, spec.weights, spec.spatial_sigma)
    wc = 1.0 if spec.count_centre else 0.0
    return gather(D, R, tdi, tdj, tw, wc, g_lo, g_hi, mild, jump, spec.printed), gamma
