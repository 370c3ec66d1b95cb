"""Training data for the CNN baselines: readers, the SGBM input disparities, labels.

Training frames (never used for evaluation; KITTI 2012/2015 and MiddEval3 are
kept for evaluation):

* Middlebury 2001/2003 ``middlebury/v2/{tsukuba,venus,cones}`` (GT =
  ``groundtruth.png`` / scale from ``info.txt``, 0 = unknown; ``teddy`` is excluded: it is
  the scene of MiddEval3 Teddy, which is evaluated, see :data:`EXCLUDED`);
* Middlebury 2005/2006 half size ``middlebury/2005-2006-half/{Cloth3,Reindeer,Wood2}``
  (``disp1.png`` / 2, 0 = unknown);
* SceneFlow ``sceneflow/`` (one FlyingThings frame) and ``flyingthings3d/`` (three frames),
  PFM disparities;
* TartanAir ``tartanair/OldTown/EasyP000/001116`` (float32 ``.npy`` disparity).

Conventions: images uint8 (H, W, 3) RGB; disparities float32 (H, W) in pixels,
NaN = invalid.  The input disparity of every training frame is OpenCV SGBM
(:data:`SGBM_PARAMS`), cached as ``.npy`` under ``baselines/data_cache/``.
Only numpy and OpenCV are needed here (no torch).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional

import cv2
import numpy as np

from confbench.errors import DatasetError, FormatError

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SHARED = ROOT.parent / "shared" / "data"
CACHE_DIR = ROOT / "baselines" / "data_cache"

#: OpenCV SGBM parameters used for every training disparity (numDisparities per frame)
SGBM_PARAMS = dict(minDisparity=0, blockSize=5, P1=8 * 3 * 25, P2=32 * 3 * 25, disp12MaxDiff=1,
                   uniquenessRatio=10, speckleWindowSize=100, speckleRange=2, preFilterCap=63,
                   mode="MODE_SGBM")

#: frames of ../shared/data used for training (dataset folder, frame id)
TRAIN_FRAMES = [
    ("middlebury/v2", "tsukuba"), ("middlebury/v2", "venus"),
    ("middlebury/v2", "cones"),
    ("middlebury/2005-2006-half", "Cloth3"), ("middlebury/2005-2006-half", "Reindeer"),
    ("middlebury/2005-2006-half", "Wood2"),
    ("sceneflow", "A-0032-0006"),
    ("flyingthings3d", "0006"), ("flyingthings3d", "0007"), ("flyingthings3d", "0008"),
    ("tartanair", "OldTown/EasyP000/001116"),
]
#: kept out of training, for evaluation only
EVAL_ONLY = ("kitti2012*", "kitti2015*", "middlebury/MiddEval3", "ccnn-official (KITTI 2012 20-23)")
#: frames left out of training although they are not themselves evaluated, with the reason
#: (the shipped lgc/otb and the 11k-iteration ccnn were trained before this exclusion, with
#: middlebury/v2/teddy; their sidecars' ``trained_on`` says so)
EXCLUDED = {
    "middlebury/v2/teddy": "same scene as MiddEval3 Teddy (trainingH/Teddy), which is evaluated",
}


# ----------------------------------------------------------------------------- readers
def read_pfm(path) -> np.ndarray:
    """Read a PFM file as float32, rows top-to-bottom (PFM stores bottom-to-top)."""
    path = Path(path)
    with open(path, "rb") as f:
        header = f.readline().strip()
        if header not in (b"Pf", b"PF"):
            raise FormatError(path, f"not a PFM file (header {header!r}, expected b'Pf' or b'PF')")
        dims = f.readline()
        while dims.startswith(b"#"):
            dims = f.readline()
        m = re.match(rb"^\s*(\d+)\s+(\d+)\s*$", dims)
        if not m:
            raise FormatError(path, f"bad PFM size line {dims!r}")
        w, h = int(m.group(1)), int(m.group(2))
        scale = float(f.readline().strip())
        endian = "<" if scale < 0 else ">"
        ch = 3 if header == b"PF" else 1
        data = np.frombuffer(f.read(), dtype=endian + "f4")
    if data.size != w * h * ch:
        raise FormatError(path, f"PFM holds {data.size} floats, expected {w}x{h}x{ch}")
    arr = data.reshape(h, w, ch)[::-1, :, 0]
    return np.ascontiguousarray(arr, dtype=np.float32)


def read_rgb(path) -> np.ndarray:
    """Read an image as uint8 (H, W, 3) RGB (alpha dropped, gray replicated)."""
    im = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if im is None:
        raise FormatError(path, "cannot be read as an image")
    if im.dtype != np.uint8:
        raise FormatError(path, f"image dtype {im.dtype}, expected uint8")
    if im.ndim == 2:
        im = np.repeat(im[:, :, None], 3, axis=2)
    return np.ascontiguousarray(im[:, :, 2::-1])


def _invalid_to_nan(d: np.ndarray) -> np.ndarray:
    d = d.astype(np.float32, copy=True)
    d[~np.isfinite(d) | (d <= 0)] = np.nan
    return d


@dataclass
class TrainFrame:
    """One training frame: RGB left/right uint8, GT float32 (NaN invalid), ndisp for SGBM."""

    name: str
    left: np.ndarray
    right: np.ndarray
    gt: np.ndarray
    ndisp: int
    disp: Optional[np.ndarray] = None  # SGBM input disparity, NaN invalid


def _load_frame(shared: Path, folder: str, fid: str) -> TrainFrame:
    base = shared / folder
    if folder == "middlebury/v2":
        d = base / fid
        info = (d / "info.txt").read_text().split()
        scale = float(info[0])
        gt = cv2.imread(str(d / "groundtruth.png"), cv2.IMREAD_GRAYSCALE).astype(np.float32) / scale
        left, right = read_rgb(d / "imL.png"), read_rgb(d / "imR.png")
    elif folder == "middlebury/2005-2006-half":
        d = base / fid
        gt = cv2.imread(str(d / "disp1.png"), cv2.IMREAD_GRAYSCALE).astype(np.float32) / 2.0
        left, right = read_rgb(d / "view1.png"), read_rgb(d / "view5.png")
    elif folder == "sceneflow":
        left = read_rgb(base / "RGB_cleanpass/left" / f"{fid}.png")
        right = read_rgb(base / "RGB_cleanpass/right" / f"{fid}.png")
        gt = read_pfm(base / "disparity/left" / f"{fid}.pfm")
    elif folder == "flyingthings3d":
        left, right = read_rgb(base / "left" / f"{fid}.png"), read_rgb(base / "right" / f"{fid}.png")
        gt = read_pfm(base / "disparity" / f"{fid}.pfm")
    elif folder == "tartanair":
        left = read_rgb(base / f"{fid}_left.png")
        right = read_rgb(base / f"{fid}_right.png")
        gt = np.load(base / f"{fid}_left_disp.npy").astype(np.float32)
    else:
        raise DatasetError(f"unknown training folder {folder}")
    gt = _invalid_to_nan(gt)
    if gt.shape != left.shape[:2]:
        raise FormatError(base / fid, f"GT shape {gt.shape} differs from image {left.shape[:2]}")
    ndisp = int(min(256, max(16, np.ceil((np.nanmax(gt) * 1.05 + 1) / 16.0) * 16)))
    return TrainFrame(f"{folder}/{fid}", left, right, gt, ndisp)


# ----------------------------------------------------------------------------- SGBM
def sgbm(left: np.ndarray, right: np.ndarray, ndisp: int) -> np.ndarray:
    """OpenCV SGBM disparity (float32 pixels, NaN = invalid) with :data:`SGBM_PARAMS`."""
    p = dict(SGBM_PARAMS)
    mode = getattr(cv2, "STEREO_SGBM_" + p.pop("mode"))
    ndisp = int(np.ceil(ndisp / 16.0) * 16)
    m = cv2.StereoSGBM_create(numDisparities=ndisp, mode=mode, **p)
    gl = cv2.cvtColor(left, cv2.COLOR_RGB2GRAY)
    gr = cv2.cvtColor(right, cv2.COLOR_RGB2GRAY)
    d = m.compute(gl, gr).astype(np.float32) / 16.0
    d[d <= 0] = np.nan
    return d


def load_training_frames(shared: Optional[Path] = None, cache_dir: Path = CACHE_DIR,
                         with_sgbm: bool = True) -> List[TrainFrame]:
    """Load :data:`TRAIN_FRAMES` (all of them; raises DatasetError if any is missing)."""
    shared = Path(shared or DEFAULT_SHARED)
    if not shared.is_dir():
        raise DatasetError(f"{shared}: shared training data folder not found")
    frames = []
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    for folder, fid in TRAIN_FRAMES:
        fr = _load_frame(shared, folder, fid)
        if with_sgbm:
            cp = cache_dir / (fr.name.replace("/", "__") + f"__sgbm{fr.ndisp}.npy")
            if cp.exists():
                fr.disp = np.load(cp)
            else:
                fr.disp = sgbm(fr.left, fr.right, fr.ndisp)
                np.save(cp, fr.disp)
        frames.append(fr)
    return frames


# ----------------------------------------------------------------------------- labels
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
