"""Synthetic "input networks" of the stress benchmark (benchmarks/stress.py): seeded degradations
of a GT disparity, right views, stacks, sparse GT. Shared by the benchmark and its tests."""
from __future__ import annotations

import numpy as np

SHAPE = (375, 1242)            # KITTI frame (H, W)
HALF = (188, 621)              # rendered, then upsampled x2


#: the synthetic input networks: Gaussian noise sigma (px), outlier fraction, outlier
#: amplitude (px), hole fraction, hole blob radius (px), edge blur (px)
NETWORKS = [
    {"name": "net-a", "sigma": 0.25, "outliers": 0.01, "amp": 10.0, "holes": 0.00, "blob": 0, "blur": 0},
    {"name": "net-b", "sigma": 0.50, "outliers": 0.04, "amp": 20.0, "holes": 0.02, "blob": 2, "blur": 1},
    {"name": "net-c", "sigma": 0.90, "outliers": 0.08, "amp": 30.0, "holes": 0.05, "blob": 4, "blur": 2},
    {"name": "net-d", "sigma": 1.50, "outliers": 0.15, "amp": 40.0, "holes": 0.10, "blob": 6, "blur": 3},
]


# --------------------------------------------------------------------------- synthetic data


def _upsample_scene(sc: dict) -> dict:
    import cv2

    H, W = SHAPE
    out = {v: cv2.resize(sc[v], (W, H), interpolation=cv2.INTER_LINEAR) for v in ("left", "right")}
    out["gt"] = (cv2.resize(sc["gt"], (W, H), interpolation=cv2.INTER_NEAREST) * np.float32(W / HALF[1])
                 ).astype(np.float32)
    return out


def right_view_disparity(gt_left: np.ndarray) -> np.ndarray:
    """Right-view disparity by forward-warping the left one (z-buffer: the largest disparity wins);
    pixels nothing maps to are NaN. float32 px."""
    H, W = gt_left.shape
    yy, xx = np.mgrid[0:H, 0:W]
    fin = np.isfinite(gt_left)
    xr = np.rint(xx - np.where(fin, gt_left, 0)).astype(np.int64)
    ok = fin & (xr >= 0) & (xr < W)
    flat = np.full(H * W, -np.inf, np.float64)
    np.maximum.at(flat, yy[ok] * W + xr[ok], gt_left[ok].astype(np.float64))
    out = flat.reshape(H, W).astype(np.float32)
    out[~np.isfinite(out)] = np.nan
    return out


def degrade(d: np.ndarray, net: dict, rng: np.random.Generator) -> np.ndarray:
    """A synthetic network's prediction from an exact disparity map (px): edge blur, Gaussian
    noise, sparse outliers and blob-shaped holes (NaN). Deterministic given ``rng``. float32."""
    import cv2

    x = d.astype(np.float32).copy()
    valid = np.isfinite(x)
    x[~valid] = 0
    if net["blur"]:
        k = 2 * net["blur"] + 1
        x = cv2.dilate(x, np.ones((k, k), np.uint8))     # foreground fattening at depth edges
    x = x + rng.normal(0, net["sigma"], x.shape).astype(np.float32)
    out = rng.random(x.shape) < net["outliers"]
    x[out] += rng.uniform(-net["amp"], net["amp"], int(out.sum())).astype(np.float32)
    x = np.clip(x, 0.5, 250.0)
    if net["holes"] > 0:
        seeds = (rng.random(x.shape) < net["holes"] / max(1, (2 * net["blob"] + 1) ** 2 / 2)).astype(np.uint8)
        k = 2 * net["blob"] + 1
        holes = cv2.dilate(seeds, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))) > 0
        x[holes] = np.nan
    x[~valid] = np.nan
    return x.astype(np.float32)


def stack_from(d: np.ndarray) -> np.ndarray:
    """A 4-level multi-scale stack (full, 1/2, 1/4, 1/8 resolution, upsampled back, px), float32."""
    import cv2

    H, W = d.shape
    filled = np.where(np.isfinite(d), d, 0).astype(np.float32)
    levels = [d.astype(np.float32)]
    for k in (2, 4, 8):
        small = cv2.resize(filled, (W // k, H // k), interpolation=cv2.INTER_AREA) / np.float32(k)
        up = cv2.resize(small, (W, H), interpolation=cv2.INTER_LINEAR) * np.float32(k)
        up[~np.isfinite(d)] = np.nan
        levels.append(up.astype(np.float32))
    return np.stack(levels)


def sparse_gt(gt: np.ndarray, frame_index: int, keep: float = 0.4, top: float = 0.3) -> np.ndarray:
    """KITTI-like sparse GT: none in the top ``top`` of rows, a fraction ``keep`` of the rest,
    a random pattern seeded by the frame index (NaN = no GT)."""
    rng = np.random.default_rng([2024, frame_index])
    m = rng.random(gt.shape) < keep
    m[: int(round(top * gt.shape[0]))] = False
    return np.where(m, gt, np.nan).astype(np.float32)
