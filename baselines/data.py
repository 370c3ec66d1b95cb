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


# labels and OTB's proxy cues: one implementation, in the package (confbench train uses them)
from confbench.training.labels import (  # noqa: E402,F401
    agreement_count, agreement_cue, correctness_labels, otb_proxy_targets, ssim_distance, texture_cue,
    uniqueness_cue, warp_right_to_left)
