"""Dataset adapters on tiny generated trees with the real folder layouts."""
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from confbench.datasets import get_dataset
from confbench.datasets.generic import FolderDataset, FolderLayout
from confbench.errors import DatasetError
from confbench.io import write_kitti_png, write_pfm

H, W = 6, 8
RNG = np.random.default_rng(3)


def img(p: Path, gray=False, h=H, w=W):
    p.parent.mkdir(parents=True, exist_ok=True)
    a = RNG.integers(0, 255, (h, w) if gray else (h, w, 3), dtype=np.uint8)
    assert cv2.imwrite(str(p), a)


def disp(h=H, w=W):
    return RNG.uniform(1, 40, (h, w)).astype(np.float32)


def kitti_gt(p: Path, d=None):
    p.parent.mkdir(parents=True, exist_ok=True)
    write_kitti_png(p, disp() if d is None else d)


def gray_png(p: Path, a):
    p.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(p), np.asarray(a, np.uint8))


# ------------------------------------------------------------------ KITTI
def make_kitti2015(root: Path, ids, missing_right=(), noc=True):
    t = root / "training"
    for i in ids:
        img(t / "image_2" / f"{i}.png")
        img(t / "image_3" / f"{i}.png") if i not in missing_right else None
        img(t / "image_2" / f"{i[:-3]}_11.png")  # second frame: not a stereo frame id
        d = disp()
        kitti_gt(t / "disp_occ_0" / f"{i}.png", d)
        if noc:
            d2 = d.copy()
            d2[:, :2] = np.nan
            kitti_gt(t / "disp_noc_0" / f"{i}.png", d2)


def test_kitti2015_sorted_and_masks(tmp_path):
    make_kitti2015(tmp_path, ["000046_10", "000005_10", "000100_10"])
    ds = get_dataset("kitti2015")
    frames = ds.frames(tmp_path)
    assert [f.frame_id for f in frames] == ["000005_10", "000046_10", "000100_10"]
    f = frames[0]
    assert f.gt.fmt == "kitti" and f.masks["noc"].fmt == "kitti-valid"
    m = f.load_masks()
    assert m["all"].all() and m["noc"].sum() == H * (W - 2) and not m["noc"][:, :2].any()
    rep = ds.check(tmp_path)
    assert rep.ok, rep.problems
    assert any("000046_10" in n and "GT valid 100.0%" in n for n in rep.notes)


def test_kitti2015_missing_right_reported(tmp_path):
    make_kitti2015(tmp_path, ["000046_10", "000001_10"], missing_right=("000046_10",))
    ds = get_dataset("kitti2015")
    frames, problems = ds.discover(tmp_path, None)
    assert problems == ["training/image_3/000046_10.png missing (left image training/image_2/000046_10.png "
                        "has no right image)"]
    assert [f.frame_id for f in frames] == ["000001_10"]
    with pytest.raises(DatasetError, match="000046_10"):
        ds.frames(tmp_path)
    assert [f.frame_id for f in ds.frames(tmp_path, skip_missing=True)] == ["000001_10"]


def test_kitti_every_problem_at_once(tmp_path):
    make_kitti2015(tmp_path, ["000001_10", "000002_10", "000003_10"], missing_right=("000001_10",))
    (tmp_path / "training/disp_occ_0/000002_10.png").unlink()
    (tmp_path / "training/disp_noc_0/000003_10.png").unlink()
    kitti_gt(tmp_path / "training/disp_occ_0/000009_10.png")
    _, problems = get_dataset("kitti2015").discover(tmp_path, "training")
    text = "\n".join(problems)
    assert len(problems) == 4, problems
    for s in ("image_3/000001_10.png missing", "disp_occ_0/000002_10.png missing",
              "disp_noc_0/000003_10.png missing", "disp_occ_0/000009_10.png has no left image"):
        assert s in text


def test_kitti2012_layout_and_testing_split(tmp_path):
    t = tmp_path / "training"
    for i in ("000000_10", "000001_10"):
        img(t / "colored_0" / f"{i}.png")
        img(t / "colored_1" / f"{i}.png")
        kitti_gt(t / "disp_occ" / f"{i}.png")
    s = tmp_path / "testing"
    img(s / "colored_0" / "000000_10.png")
    img(s / "colored_1" / "000000_10.png")
    ds = get_dataset("kitti2012")
    fr = ds.frames(tmp_path)
    assert [f.frame_id for f in fr] == ["000000_10", "000001_10"] and fr[0].masks == {}
    te = ds.frames(tmp_path, split="testing")
    assert len(te) == 1 and te[0].gt is None
    # the split folder itself as root
    assert len(ds.frames(t)) == 2
    rep = ds.check(tmp_path, split="testing")
    assert rep.ok and "no ground truth" in rep.notes[0]
    # training without any GT folder: one problem, and no GT-less training frames
    import shutil
    shutil.rmtree(t / "disp_occ")
    frames, problems = ds.discover(tmp_path, "training")
    assert frames == [] and problems == ["training/disp_occ/ missing (training split needs ground truth)"]


def test_deep_check_size_mismatch_and_empty_gt(tmp_path):
    make_kitti2015(tmp_path, ["000001_10", "000002_10"], noc=False)
    t = tmp_path / "training"
    img(t / "image_3" / "000001_10.png", h=H + 1)
    kitti_gt(t / "disp_occ_0" / "000002_10.png", np.full((H, W), np.nan, np.float32))
    rep = get_dataset("kitti2015").check(tmp_path)
    text = "\n".join(rep.problems)
    assert "000001_10: left image" in text and f"{W}x{H + 1}" in text
    assert "000002_10: ground truth" in text and "no valid pixel" in text
    (t / "disp_occ_0" / "000002_10.png").write_bytes(b"broken")
    rep = get_dataset("kitti2015").check(tmp_path)
    assert any("000002_10: ground truth unreadable" in p for p in rep.problems)
    assert len(rep.problems) == 2  # both frames' problems, not just the first


# ------------------------------------------------------------------ Middlebury
def make_midd(base: Path, res, scene, gt=True, mask=True, calib=True):
    sd = base / f"training{res}" / scene
    img(sd / "im0.png")
    img(sd / "im1.png")
    if gt:
        d = disp()
        d[0, 0] = np.inf
        write_pfm(sd / "disp0GT.pfm", d)
    if mask:
        m = np.full((H, W), 255, np.uint8)
        m[:, 0] = 128
        m[0, :] = 0
        gray_png(sd / "mask0nocc.png", m)
    if calib:
        (sd / "calib.txt").write_text("cam0=[1 0 0; 0 1 0; 0 0 1]\nndisp=64\nvmin=1\nvmax=40\n")
    return sd


def test_middeval3_ids_and_roots(tmp_path):
    me = tmp_path / "MiddEval3"
    make_midd(me, "Q", "Motorcycle")
    make_midd(me, "Q", "Adirondack")
    make_midd(me, "H", "Teddy", mask=False, calib=False)
    ds = get_dataset("middlebury")
    ids = [f.frame_id for f in ds.frames(tmp_path)]
    assert ids == ["H/Teddy", "Q/Adirondack", "Q/Motorcycle"]
    q = ds.frames(tmp_path, split="Q")
    assert [f.frame_id for f in q] == ["Adirondack", "Motorcycle"]
    assert q[1].ndisp == 64 and q[1].meta["resolution"] == "Q" and q[1].meta["vmax"] == 40
    assert [f.frame_id for f in ds.frames(me, split="H")] == ["Teddy"]
    assert [f.frame_id for f in ds.frames(me / "trainingQ")] == ["Adirondack", "Motorcycle"]
    m = q[1].load_masks()
    gt = q[1].load_gt()
    assert np.isnan(gt[0, 0])  # +inf -> NaN
    # noc = 255 only, and within valid GT
    assert m["noc"].sum() == (H - 1) * (W - 1)
    rep = ds.check(tmp_path)
    assert rep.ok, rep.problems


def test_middeval3_missing_gt_is_a_problem(tmp_path):
    make_midd(tmp_path, "Q", "Motorcycle")
    make_midd(tmp_path, "Q", "Pipes", gt=False)
    frames, problems = get_dataset("middlebury").discover(tmp_path, None)
    assert [f.frame_id for f in frames] == ["Motorcycle"]
    assert problems == ["trainingQ/Pipes/disp0GT.pfm missing (scene trainingQ/Pipes has no ground truth)"]
    with pytest.raises(DatasetError, match="unknown split"):
        get_dataset("middlebury").discover(tmp_path, "X")


def test_middlebury_legacy_layouts(tmp_path):
    sd = tmp_path / "v2" / "venus"
    img(sd / "imL.png")
    img(sd / "imR.png")
    raw = RNG.integers(8, 160, (H, W)).astype(np.uint8)
    raw[0, 0] = 0
    gray_png(sd / "groundtruth.png", raw)
    noc = np.full((H, W), 255, np.uint8)
    noc[:, 0] = 0
    cv2.imwrite(str(sd / "nonocc.png"), np.repeat(noc[..., None], 3, 2))  # 3 identical channels, as shipped
    (sd / "info.txt").write_text("8\n20")
    y = tmp_path / "2005" / "Art"
    img(y / "view1.png", w=600)
    img(y / "view5.png", w=600)
    raw5 = RNG.integers(2, 200, (H, 600)).astype(np.uint8)
    gray_png(y / "disp1.png", raw5)
    (y / "drange.txt").write_text("dmin=0\ndmax=128")
    ds = get_dataset("middlebury-legacy")
    fr = ds.frames(tmp_path)
    assert [f.frame_id for f in fr] == ["2005/Art", "v2/venus"]
    art, venus = fr
    np.testing.assert_allclose(venus.load_gt()[raw > 0], raw[raw > 0] / 8.0)
    assert np.isnan(venus.load_gt()[0, 0]) and venus.ndisp == 20
    assert venus.load_masks()["noc"].sum() == H * (W - 1) - 0  # column 0 excluded (raw[0,0] there too)
    assert art.gt.scale == 2 and art.ndisp == 128
    np.testing.assert_allclose(art.load_gt(), raw5 / 2.0)
    assert [f.frame_id for f in ds.frames(tmp_path, split="v2")] == ["v2/venus"]
    (sd / "info.txt").unlink()
    assert ds.frames(tmp_path, split="v2")[0].meta["scale_source"].startswith("known default")
    sd2 = tmp_path / "v2" / "mystery"
    img(sd2 / "imL.png")
    img(sd2 / "imR.png")
    gray_png(sd2 / "groundtruth.png", raw)
    _, problems = ds.discover(tmp_path, None)
    assert problems == ["v2/mystery/info.txt missing (the GT scale of scene v2/mystery is unknown)"]


# ------------------------------------------------------------------ ETH3D
def test_eth3d_generated_tree(tmp_path):
    for s in ("delivery_area_1l", "electro_1l", "playground_1l"):
        img(tmp_path / "two_view_training" / s / "im0.png", gray=True)
        img(tmp_path / "two_view_training" / s / "im1.png", gray=True)
        if s != "playground_1l":
            d = disp()
            d[1, 1] = np.inf
            write_pfm(tmp_path / "two_view_training_gt" / s / "disp0GT.pfm", d)
            gray_png(tmp_path / "two_view_training_gt" / s / "mask0nocc.png", np.full((H, W), 255))
    (tmp_path / "two_view_training_gt" / "playground_1l").mkdir(parents=True)
    ds = get_dataset("eth3d")
    frames, problems = ds.discover(tmp_path, None)
    assert [f.frame_id for f in frames] == ["delivery_area_1l", "electro_1l"]
    assert problems == ["two_view_training_gt/playground_1l/disp0GT.pfm missing "
                        "(scene playground_1l has no ground truth)"]
    f = frames[0]
    im = f.load_left()
    assert im.shape == (H, W, 3) and (im[..., 0] == im[..., 2]).all()
    m = f.load_masks()
    assert m["noc"].sum() == H * W - 1 and not m["all"][1, 1]


# ------------------------------------------------------------------ SceneFlow / TartanAir / folder
def test_sceneflow_three_layouts(tmp_path):
    a = tmp_path / "a"
    for side in ("left", "right"):
        img(a / "RGB_cleanpass" / side / "A-0001-0006.png")
        write_pfm(a / "disparity" / side / "A-0001-0006.pfm", disp())
    occ = np.zeros((H, W), np.uint8)
    occ[:, :2] = 255
    gray_png(a / "occlusion" / "left" / "A-0001-0006.png", occ)
    img(a / "RGB_cleanpass" / "left" / "A-0001-0007.png")  # no right / GT
    ds = get_dataset("sceneflow")
    frames, problems = ds.discover(a, None)
    assert [f.frame_id for f in frames] == ["A-0001-0006"] and len(problems) == 2
    assert frames[0].load_masks()["noc"].sum() == H * (W - 2)  # 255 = occluded
    assert frames[0].gt_right is not None
    b = tmp_path / "b"
    for i in ("0008", "0006"):
        img(b / "left" / f"{i}.png")
        img(b / "right" / f"{i}.png")
        write_pfm(b / "disparity" / f"{i}.pfm", disp())
    assert [f.frame_id for f in ds.frames(b)] == ["0006", "0008"]
    c = tmp_path / "c"
    seq = "TEST/A/0000"
    for side in ("left", "right"):
        img(c / "frames_cleanpass" / seq / side / "0006.png")
    write_pfm(c / "disparity" / seq / "left" / "0006.pfm", disp())
    fr = ds.frames(c)
    assert [f.frame_id for f in fr] == ["TEST/A/0000/0006"] and fr[0].gt_right is None
    assert ds.frames(c, split="TEST") and not ds.discover(c, "TRAIN")[0]


def test_tartanair(tmp_path):
    d = tmp_path / "OldTown" / "EasyP000"
    img(d / "001116_left.png")
    img(d / "001116_right.png")
    np.save(d / "001116_left_disp.npy", disp())
    img(d / "000001_left.png")
    frames, problems = get_dataset("tartanair").discover(tmp_path, None)
    assert [f.frame_id for f in frames] == ["OldTown/EasyP000/001116"]
    assert len(problems) == 2 and "000001_right.png missing" in problems[0]


def test_folder_layout_file_and_object(tmp_path):
    for i in ("b", "a", "sub/c"):
        img(tmp_path / "L" / f"{i}.png")
        img(tmp_path / "R" / f"{i}.png")
        kitti_gt(tmp_path / "G" / f"{i}_gt.png")
    (tmp_path / "R" / "b.png").unlink()
    spec = {"left": "L/{id}.png", "right": "R/{id}.png", "gt": "G/{id}_gt.png", "gt_fmt": "kitti",
            "masks": {"valid": {"pattern": "G/{id}_gt.png", "fmt": "kitti-valid"}}}
    (tmp_path / "confbench-dataset.json").write_text(json.dumps(spec))
    frames, problems = get_dataset("folder").discover(tmp_path, None)
    assert [f.frame_id for f in frames] == ["a", "sub/c"]
    assert problems == ["R/b.png missing (left image L/b.png has no right image)"]
    assert frames[0].load_masks()["valid"].all()
    (tmp_path / "confbench-dataset.toml").write_text('left = "L/{id}.png"\nright = "R/{id}.png"\n')
    (tmp_path / "confbench-dataset.json").unlink()
    fr2, pr2 = get_dataset("folder").discover(tmp_path, None)
    assert [f.frame_id for f in fr2] == ["a", "sub/c"] and fr2[0].gt is None
    own = FolderDataset(FolderLayout(left="L/{id}.png", gt="G/{id}_gt.png", name="mine"))
    assert [f.frame_id for f in own.frames(tmp_path)] == ["a", "b", "sub/c"]
    from confbench.errors import ConfigError
    with pytest.raises(ConfigError, match="placeholder"):
        FolderLayout.from_dict({"left": "L/x.png"})
    with pytest.raises(ConfigError, match="unknown key"):
        FolderLayout.from_dict({"left": "L/{id}.png", "rigth": "x"})
