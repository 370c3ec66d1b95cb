"""Readers and adapters on the real samples in ../shared/data (skipped when absent).

Expected numbers were measured from the raw files with cv2 directly; each test
also recomputes them independently of confbench's readers.
"""
import cv2
import numpy as np
import pytest

from confbench.datasets import get_dataset
from confbench.io import read_disparity, read_mask
from conftest import need_shared

pytestmark = pytest.mark.shared


@pytest.mark.parametrize("fid,count,raw_min,raw_max", [
    ("000046_10", 55068, 1247, 16829),
    ("000005_10", 91126, 1214, 25907),
])
def test_kitti2015_gt_statistics(fid, count, raw_min, raw_max):
    p = need_shared("kitti2015", "training", "disp_occ_0", f"{fid}.png")
    raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and raw.shape == (375, 1242)
    assert ((raw > 0).sum(), raw[raw > 0].min(), raw[raw > 0].max()) == (count, raw_min, raw_max)
    d = read_disparity(p)
    assert d.dtype == np.float32 and d.shape == (375, 1242)
    assert np.isfinite(d).sum() == count
    assert np.nanmin(d) == raw_min / 256 and np.nanmax(d) == raw_max / 256
    np.testing.assert_array_equal(np.isfinite(d), raw > 0)


def test_kitti2015_check_reports_real_frames():
    root = need_shared("kitti2015")
    rep = get_dataset("kitti2015").check(root)
    assert rep.problems == []
    assert [f.frame_id for f in rep.frames] == ["000005_10", "000046_10"]
    note = next(n for n in rep.notes if n.startswith("000046_10"))
    assert "1242x375" in note and "(55068 px)" in note and "4.87..65.74 px" in note


def test_middeval3_motorcycle_mask_semantics():
    sd = need_shared("middlebury", "MiddEval3", "trainingQ", "Motorcycle")
    raw = cv2.imread(str(sd / "mask0nocc.png"), cv2.IMREAD_UNCHANGED)
    counts = [(raw == v).sum() for v in (255, 128, 0)]
    assert counts == [319078, 41515, 7684] and sum(counts) == 497 * 741
    assert read_mask(sd / "mask0nocc.png").sum() == 319078
    gt = read_disparity(sd / "disp0GT.pfm")
    # unknown GT (+inf in the file) is exactly the mask's 0 pixels
    np.testing.assert_array_equal(~np.isfinite(gt), raw == 0)
    fr = get_dataset("middlebury").frames(sd.parents[1], split="Q")
    assert [f.frame_id for f in fr] == ["Motorcycle"] and fr[0].ndisp == 70
    m = fr[0].load_masks()
    assert m["noc"].sum() == 319078 and m["all"].sum() == 319078 + 41515


@pytest.mark.parametrize("split,ids", [(None, ["H/Teddy", "Q/Motorcycle"]), ("Q", ["Motorcycle"]), ("H", ["Teddy"])])
def test_middeval3_check(split, ids):
    root = need_shared("middlebury")
    rep = get_dataset("middlebury").check(root, split=split)
    assert rep.problems == [] and [f.frame_id for f in rep.frames] == ids


@pytest.mark.parametrize("scene,scale", [("tsukuba", 16), ("venus", 8), ("teddy", 4), ("cones", 4)])
def test_legacy_v2_scales(scene, scale):
    sd = need_shared("middlebury", "v2", scene)
    assert float((sd / "info.txt").read_text().split()[0]) == scale
    f = next(f for f in get_dataset("middlebury-legacy").frames(sd.parent) if f.frame_id == scene)
    assert f.gt.scale == scale
    raw = cv2.imread(str(sd / "groundtruth.png"), cv2.IMREAD_GRAYSCALE)
    gt = f.load_gt()
    np.testing.assert_array_equal(np.isfinite(gt), raw > 0)
    np.testing.assert_allclose(gt[raw > 0], raw[raw > 0] / scale)
    noc = cv2.imread(str(sd / "nonocc.png"), cv2.IMREAD_GRAYSCALE) == 255
    m = f.load_masks()
    np.testing.assert_array_equal(m["noc"], noc & (raw > 0))
    assert m["noc"].sum() < m["all"].sum()


@pytest.mark.parametrize("scene", ["Cloth3", "Reindeer", "Wood2"])
def test_legacy_2005_scale_two(scene):
    sd = need_shared("middlebury", "2005-2006-half", scene)
    f = next(f for f in get_dataset("middlebury-legacy").frames(sd.parents[1]) if f.frame_id.endswith(scene))
    assert f.gt.scale == 2
    raw = cv2.imread(str(sd / "disp1.png"), cv2.IMREAD_UNCHANGED)
    gt = f.load_gt()
    np.testing.assert_allclose(gt[raw > 0], raw[raw > 0] / 2.0)
    assert np.isnan(gt[raw == 0]).all()


def test_legacy_check_all():
    root = need_shared("middlebury")
    rep = get_dataset("middlebury-legacy").check(root)
    assert rep.problems == [] and len(rep.frames) == 7


def test_kitti2012_whole_pixel_prediction():
    p = need_shared("kitti2012-example", "prediction", "000000_10.png")
    raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    ok = (raw > 0) & (raw < 65535)
    assert (raw == 65535).sum() == 41021 and ok.sum() == 408367
    d = read_disparity(p, fmt="png", scale=1, invalid=65535)
    np.testing.assert_array_equal(np.isfinite(d), ok)
    assert np.nanmin(d) == 1 and np.nanmax(d) == 255
    np.testing.assert_array_equal(d[ok], raw[ok].astype(np.float32))


def test_sceneflow_and_tartanair_real():
    sf = need_shared("sceneflow")
    fr = get_dataset("sceneflow").frames(sf)
    assert [f.frame_id for f in fr] == ["A-0032-0006"]
    occ = cv2.imread(str(sf / "occlusion/left/A-0032-0006.png"), cv2.IMREAD_UNCHANGED)
    assert (occ[:, :5] == 255).all()  # the left border of the left view is occluded: 255 = occluded
    assert fr[0].load_masks()["noc"].sum() == (occ == 0).sum()
    assert fr[0].load_left().shape == (540, 960, 3)  # RGBA on disk
    ft = get_dataset("sceneflow").check(need_shared("flyingthings3d"))
    assert ft.problems == [] and [f.frame_id for f in ft.frames] == ["0006", "0007", "0008"]
    ta = get_dataset("tartanair").check(need_shared("tartanair"))
    assert ta.problems == [] and [f.frame_id for f in ta.frames] == ["OldTown/EasyP000/001116"]
