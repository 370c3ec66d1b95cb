"""ddcv-ref against the authors' own vote function (CwLiuzzZ/Un-ViTAStereo), on KITTI 2015 000046.

Skips unless torch is installed, ../shared/data is present and a local copy of the authors'
code exists (NOT part of confbench; keep it outside the repository):

    CONFBENCH_UNVITA=/tmp/Un-ViTAStereo   # holds toolkit/function/depth_function/*.py and
                                         # toolkit/function/base_function.py
Inputs: an SGBM disparity of the left and right views (OpenCV) and a smooth relative depth
(the GT disparity, hole-filled with the nearest GT value and Gaussian-blurred), cropped to
256×512 so that the authors' unfold-based code stays below ~1.5 GB of memory.
"""
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import need_shared

UNVITA = Path(os.environ.get("CONFBENCH_UNVITA", "/tmp/Un-ViTAStereo"))


def authors_modules():
    torch = pytest.importorskip("torch")
    if not (UNVITA / "toolkit/function/depth_function/local_ranking_loss.py").is_file():
        pytest.skip(f"the authors' code is not at {UNVITA}: set CONFBENCH_UNVITA to a checkout of "
                    f"github.com/CwLiuzzZ/Un-ViTAStereo (the folder holding toolkit/function/depth_function/); "
                    f"needs torch and ../shared/data (README: 'DDCV against the authors' code')")
    if str(UNVITA) not in sys.path:
        sys.path.insert(0, str(UNVITA))
    from toolkit.function import base_function as bf
    from toolkit.function.depth_function import depth_function as df
    from toolkit.function.depth_function import local_ranking_loss as lrl

    orig = bf.distance_weight_init
    lrl.distance_weight_init = lambda *a, **k: orig(*a, **{**k, "device": "cpu"})  # code hard-codes cuda
    return torch, lrl, df


def kitti_inputs():
    import cv2
    from scipy import ndimage

    root = need_shared("kitti2015", "training")
    L = cv2.imread(str(root / "image_2/000046_10.png"), cv2.IMREAD_GRAYSCALE)
    Rimg = cv2.imread(str(root / "image_3/000046_10.png"), cv2.IMREAD_GRAYSCALE)
    gt = cv2.imread(str(root / "disp_occ_0/000046_10.png"), cv2.IMREAD_UNCHANGED).astype(np.float32) / 256
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=128, blockSize=5, P1=200, P2=800,
                                 uniquenessRatio=5, disp12MaxDiff=-1)
    dl = sgbm.compute(L, Rimg).astype(np.float32) / 16
    dr = sgbm.compute(Rimg[:, ::-1].copy(), L[:, ::-1].copy())[:, ::-1].astype(np.float32) / 16
    dl[dl <= 0] = 0
    dr[dr <= 0] = 0
    idx = ndimage.distance_transform_edt(gt <= 0, return_distances=False, return_indices=True)
    prior = cv2.GaussianBlur(gt[tuple(idx)], (0, 0), 6).astype(np.float32)
    crop = (slice(100, 356), slice(400, 912))
    return dl[crop].copy(), dr[crop].copy(), prior[crop].copy()


def authors_score(torch, lrl, df, dl, depth):
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a))[None, None]
    d, r = t(dl), t(depth)
    thr = (torch.abs(df.gradient_window(r, abs=False, rad=1)).mean()
           / torch.abs(df.gradient_window(d, abs=False, rad=1)).mean())
    with torch.no_grad():
        score = lrl.LoRa_Window_Vote_test(d.clone(), r, thr=thr, return_score=True)
    return score[0, 0].numpy(), float(thr)


def test_ref_matches_authors_vote_function():
    torch, lrl, df = authors_modules()
    from confbench.methods.ddcv.refvariant import ddcv_ref_confidence

    dl, dr, prior = kitti_inputs()
    score, thr = authors_score(torch, lrl, df, dl, prior)
    conf, gamma = ddcv_ref_confidence(dl, prior, lr_check=False, return_gamma=True)
    valid = dl > 0
    assert valid.mean() > 0.5
    assert gamma == pytest.approx(thr, rel=1e-5)
    diff = np.abs(conf - (1 - score))[valid]
    print(f"\nauthors vs ddcv-ref: gamma {thr:.6g} vs {gamma:.6g}; max |diff| {diff.max():.3g}, "
          f"mean {diff.mean():.3g}, pixels > 1e-5: {(diff > 1e-5).sum()} of {diff.size}")
    assert diff.max() < 1e-5


def test_lr_step_matches_authors_warp():
    torch, lrl, df = authors_modules()
    from confbench.methods.ddcv.reference import warp_right_to_left
    from confbench.methods.ddcv.refvariant import lr_unconfident

    dl, dr, _ = kitti_inputs()
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a))[None, None]
    warped = df.tensor_warp(t(dr), t(dl))[0, 0].numpy()
    ours = warp_right_to_left(dl, dr)
    werr = np.abs(ours - warped).max()
    print(f"\nwarp: max |ours - authors| {werr:.3g} px (float32 grid coordinates in torch)")
    assert werr < 1e-2
    dense = np.where(dl > 0, dl, 1.0).astype(np.float32)  # the authors' maps are dense
    diff = torch.abs(df.tensor_warp(t(dr), t(dense)) - t(dense))
    theirs = (diff > torch.quantile(diff, 0.85))[0, 0].numpy()
    mine = lr_unconfident(dense, dr, 0.85)
    print(f"\nLR mask: {np.mean(mine != theirs) * 100:.4f} % of pixels differ")
    assert np.mean(mine != theirs) < 1e-3
