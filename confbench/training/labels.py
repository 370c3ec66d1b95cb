"""Training targets of the learned baselines (numpy + OpenCV, no torch).

* :func:`correctness_labels`: CCNN / ConfNet / LGC (Poggi & Mattoccia 2016; Tosi et al. 2018):
  1 where |d - GT| <= 3 px, weight 1 where both GT and the input disparity are valid;
* :func:`otb_proxy_targets`: OTB's proxy supervision (Poggi et al. 2020) from three cues of the
  input disparity and the images (texture / reprojection, agreement, uniqueness).

Conventions: disparities float32 (H, W) pixels, NaN = invalid; images uint8 (H, W, 3) RGB.
"""
from __future__ import annotations

import cv2
import numpy as np

def correctness_labels(disp: np.ndarray, gt: np.ndarray, tau: float = 3.0):
    """Labels for CCNN / ConfNet / LGC: 1 where |d - GT| <= tau.

    Returns ``(label float32, weight float32)``; weight is 1 where both GT and
    the input disparity are valid, else 0.
    """
    valid = np.isfinite(gt) & np.isfinite(disp)
    err = np.abs(np.where(valid, disp - gt, np.inf))
    return (err <= tau).astype(np.float32), valid.astype(np.float32)


def _box3(x: np.ndarray) -> np.ndarray:
    """3x3 mean over the neighbours inside the image (like TF avg_pool with SAME padding)."""
    x = np.asarray(x, np.float32)
    n = cv2.blur(np.ones(x.shape[:2], np.float32), (3, 3), borderType=cv2.BORDER_CONSTANT)
    s = cv2.blur(x, (3, 3), borderType=cv2.BORDER_CONSTANT)
    return s / (n[..., None] if x.ndim == 3 else n)


def ssim_distance(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(1 - SSIM)/2 clipped to [0, 1] over 3x3 windows, per channel (float images in [0, 1])."""
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    mx, my = _box3(x), _box3(y)
    sx = _box3(x * x) - mx * mx
    sy = _box3(y * y) - my * my
    sxy = _box3(x * y) - mx * my
    s = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sx + sy + c2))
    return np.clip((1 - s) / 2, 0, 1)


def warp_right_to_left(right: np.ndarray, disp: np.ndarray) -> np.ndarray:
    """Sample the right image at (x - d, y) bilinearly (border clamped); float32 output."""
    h, w = disp.shape
    xs = np.arange(w, dtype=np.float32)[None, :] - np.nan_to_num(disp, nan=0.0)
    ys = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, axis=1)
    return cv2.remap(right.astype(np.float32), xs.astype(np.float32), ys, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)


def texture_cue(left: np.ndarray, right: np.ndarray, disp: np.ndarray) -> np.ndarray:
    """1 where the reprojection error (0.85 SSIM + 0.15 L1, summed over RGB in [0,1]) of the
    right image warped by ``disp`` is lower than the error of the unwarped right image."""
    l = left.astype(np.float32) / 255.0
    r = right.astype(np.float32) / 255.0
    wr = warp_right_to_left(r, disp)
    rep = (0.85 * ssim_distance(wr, l) + 0.15 * np.abs(wr - l)).sum(-1)
    ident = (0.85 * ssim_distance(l, r) + 0.15 * np.abs(l - r)).sum(-1)
    return (ident > rep).astype(np.float32)


def agreement_count(disp: np.ndarray, radius: int = 2, tau: float = 1.0) -> np.ndarray:
    """Number of the (2r+1)^2 - 1 neighbours whose disparity is within ``tau`` px (NaN = 0,
    outside the image = 0, as the reference zero-pads)."""
    d = np.nan_to_num(disp, nan=0.0).astype(np.float32)
    h, w = d.shape
    p = np.pad(d, radius)
    cnt = np.zeros((h, w), np.float32)
    for dy in range(-radius, radius + 1):  # loop over the 24 offsets, not pixels
        for dx in range(-radius, radius + 1):
            if dy == 0 and dx == 0:
                continue
            nb = p[radius + dy:radius + dy + h, radius + dx:radius + dx + w]
            cnt += (np.abs(nb - d) < tau)
    return cnt


def agreement_cue(disp: np.ndarray) -> np.ndarray:
    """1 where more than 12 of the 24 neighbours in the 5x5 window agree within 1 px."""
    return (agreement_count(disp, 2, 1.0) > 12).astype(np.float32)


def uniqueness_cue(disp: np.ndarray) -> np.ndarray:
    """1 at the first pixel (smallest x) of each row that hits a given target column
    ``x - round(d)`` in the right image; 0 at later pixels hitting the same column."""
    h, w = disp.shape
    d = np.nan_to_num(disp, nan=0.0)
    tgt = np.arange(w)[None, :] - np.floor(d + 0.5).astype(np.int64)
    key = (np.arange(h)[:, None] * (3 * w) + (tgt + w)).ravel()  # unique per (row, target)
    _, first = np.unique(key, return_index=True)
    out = np.zeros(h * w, np.float32)
    out[first] = 1
    return out.reshape(h, w)


def otb_proxy_targets(left, right, disp, p_cues=("t", "a", "u"), q_cues=("t", "a")):
    """OTB proxy supervision: returns ``(target, weight)`` float32 (H, W).

    P = product of the chosen cues, Q = product of (1 - cue); target = P (1 - Q),
    weight = P + Q, and 0 where the input disparity is invalid (NaN).
    """
    cues = {"t": texture_cue(left, right, disp), "a": agreement_cue(disp), "u": uniqueness_cue(disp)}
    P = np.ones(disp.shape, np.float32)
    Q = np.ones(disp.shape, np.float32)
    for c in p_cues:
        P *= cues[c]
    for c in q_cues:
        Q *= 1 - cues[c]
    weight = (P + Q) * np.isfinite(disp)
    return (P * (1 - Q)).astype(np.float32), weight.astype(np.float32)
