"""Plain-numpy re-statements of the evaluation, for tests that must not call confbench.metrics.

Written from the README's protocol table, not from confbench's code: pooled density-EPE curve at
densities k/steps, prefix = floor(density x N) most confident pixels, exact ties = the expected
prefix sum under a uniformly random order inside each tie block, trapezoid AUC x 100.
"""
import math

import numpy as np

#: NumPy's trapezoidal rule: np.trapezoid from NumPy 2.0, np.trapz before (NumPy >= 1.23 supported)
np_trapezoid = np.trapezoid if hasattr(np, "trapezoid") else np.trapz


def exact_ties_curve(err, conf, steps: int = 20) -> np.ndarray:
    err = np.asarray(err, np.float64).ravel()
    conf = np.asarray(conf, np.float64).ravel()
    conf = np.where(np.isnan(conf), -np.inf, conf)  # non-finite confidences rank least confident
    n = err.size
    # tie blocks in descending confidence: (size, sum of errors)
    vals, inv = np.unique(-conf, return_inverse=True)
    sizes = np.bincount(inv, minlength=vals.size).astype(np.float64)
    sums = np.bincount(inv, weights=err, minlength=vals.size)
    csize, csum = np.concatenate([[0], np.cumsum(sizes)]), np.concatenate([[0], np.cumsum(sums)])
    out = []
    for j in range(steps + 1):
        k = math.floor(j * n / steps)
        if j == 0:
            k = 0
        if k == 0:
            out.append(0.0)  # density 0: the empty prefix (confbench and SEDNet: 0)
            continue
        b = int(np.searchsorted(csize, k, side="right") - 1)  # blocks 0..b-1 fully inside
        s = csum[b] + ((k - csize[b]) / sizes[b] * sums[b] if b < sizes.size and k > csize[b] else 0.0)
        out.append(s / k)
    return np.array(out)


def exact_ties_curve_from_tables(tables, steps: int = 20) -> np.ndarray:
    """:func:`exact_ties_curve` from per-frame tie tables ``(values, counts, error sums (first row))`` instead of
    pixels: merge equal values over frames, then the same block interpolation."""
    v = np.concatenate([np.asarray(t[0], np.float64) for t in tables])
    n_ = np.concatenate([np.asarray(t[1], np.float64) for t in tables])
    s_ = np.concatenate([np.asarray(t[2], np.float64).reshape(-1, len(t[0]))[0] for t in tables])
    vals, inv = np.unique(-v, return_inverse=True)
    sizes = np.bincount(inv, weights=n_, minlength=vals.size)
    sums = np.bincount(inv, weights=s_, minlength=vals.size)
    csize, csum = np.concatenate([[0], np.cumsum(sizes)]), np.concatenate([[0], np.cumsum(sums)])
    n = int(csize[-1])
    out = []
    for j in range(steps + 1):
        k = math.floor(j * n / steps)
        if k == 0:
            out.append(0.0)
            continue
        b = int(np.searchsorted(csize, k, side="right") - 1)
        s = csum[b] + ((k - csize[b]) / sizes[b] * sums[b] if b < sizes.size and k > csize[b] else 0.0)
        out.append(s / k)
    return np.array(out)


def trapezoid_auc(curve, steps: int = 20) -> float:
    y = np.asarray(curve, np.float64)
    return float(((y[1:] + y[:-1]) / 2).sum() / steps)


def sednet_loss_brute_force(log_s, disps, gt, weights) -> float:
    """SEDNet's loss (Chen et al., CVPR 2023) one pixel at a time: per scale k with weight w_k,
    w_k * (mean over EPE inliers (|EPE - mean| < 3 std) of EPE / sigma + log sigma, plus the KL
    divergence of the soft histograms of EPE and sigma, bin centres mean(EPE) + b * std(EPE),
    b = logspace(0, log10 6, 11) - 1, soft assignment softmax(10 exp(-(c - x)^2 / 5)))."""
    n = gt.size
    bins = 10 ** np.linspace(0, np.log10(6), 11) - 1
    total = 0.0
    for k, w in enumerate(weights):
        epe = np.abs(disps[:, k] - gt)
        sig = np.exp(log_s[:, k])
        mu, sd_ = epe.mean(), epe.std(ddof=1)
        centres = mu + bins * sd_
        p_e, p_s = np.zeros(11), np.zeros(11)
        for i in range(n):
            for x, p in ((epe[i], p_e), (sig[i], p_s)):
                a = 10 * np.exp(-(centres - x) ** 2 / 5)
                p += np.exp(a) / np.exp(a).sum() / n
        kl = np.sum(p_e * np.log(p_e / p_s))
        inl = np.abs(epe - mu) < 3 * sd_
        total += w * (np.mean(epe[inl] / sig[inl] + log_s[inl, k]) + kl)
    return total
