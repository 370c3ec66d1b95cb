"""The bundled ``sample`` dataset and the procedural stereo renderer."""
import os
import pickle

import cv2
import numpy as np
import pytest

from confbench.datasets import get_dataset
from confbench.datasets import sample as S
from confbench.errors import ConfigError, DatasetError


@pytest.fixture(scope="module")
def sample_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("sample") / "generated"
    frames = get_dataset("sample").frames(root)
    return root, frames


def _warp_right_to_left(right, gt):
    h, w = gt.shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    return cv2.remap(right.astype(np.float32), xx - gt, yy, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=-1.0)


@pytest.mark.parametrize("kind", S.KINDS)
def test_render_gt_reproduces_left_by_warping_right(kind):
    r = S.render_scene(kind, seed=11, shape=(120, 168))
    assert r["left"].dtype == np.uint8 and r["left"].shape == (120, 168, 3)
    assert r["gt"].dtype == np.float32 and np.isfinite(r["gt"]).all() and (r["gt"] > 0).all()
    assert r["noc"].dtype == bool and 0.8 < r["noc"].mean() < 0.99  # the scenes have occlusions
    assert r["ndisp"] % 16 == 0 and r["ndisp"] > r["gt"].max()
    diff = np.abs(_warp_right_to_left(r["right"], r["gt"]) - r["left"].astype(np.float32)).mean(axis=2)
    noc = r["noc"]
    # visible pixels: only interpolation and 1-grey-level sensor noise remain
    assert np.median(diff[noc]) < 1.5
    assert np.percentile(diff[noc], 90) < 3.0  # a 0.5 px or 3 % GT error fails these
    # occluded pixels see another surface: the mask is meaningful
    occ = ~noc & (_warp_right_to_left(r["right"], r["gt"])[..., 0] >= 0)
    assert np.median(diff[occ]) > 10.0


@pytest.mark.parametrize("kind", S.KINDS)
def test_noc_mask_agrees_with_zbuffer_forward_warp(kind):
    r = S.render_scene(kind, seed=5, shape=(96, 128))
    gt = r["gt"]
    h, w = gt.shape
    yy, xx = np.mgrid[0:h, 0:w]
    xt = np.rint(xx - gt).astype(int)
    inside = (xt >= 0) & (xt < w)
    zbuf = np.full((h, w), -np.inf)
    np.maximum.at(zbuf, (yy[inside], xt[inside]), gt[inside])  # the largest disparity wins each target pixel
    vis = np.zeros((h, w), bool)
    vis[inside] = gt[inside] >= zbuf[yy[inside], xt[inside]] - 0.5
    assert (vis == r["noc"]).mean() > 0.98


def test_render_ground_plane_disparity_is_analytic():
    # the ground plane Y = 1.2 (camera height) seen at row y has depth f*1.2/(y - cy): d = B (y - cy) / 1.2
    h, w = 100, 140
    r = S.render_scene("boxes", seed=2, shape=(h, w))
    expected = S.BASELINE * ((h - 1) - (h - 1) / 2.0) / 1.2
    bottom = r["gt"][-1]
    assert np.mean(np.abs(bottom - expected) < 1e-3) > 0.8


def test_render_deterministic_and_seed_dependent():
    a = S.render_scene("sphere", seed=4, shape=(64, 96))
    b = S.render_scene("sphere", seed=4, shape=(64, 96))
    c = S.render_scene("sphere", seed=5, shape=(64, 96))
    for k in ("left", "right", "gt", "noc"):
        assert np.array_equal(a[k], b[k])
    assert not np.array_equal(a["left"], c["left"])
    with pytest.raises(ConfigError, match="unknown scene kind"):
        S.render_scene("teapot", 0, (64, 64))


def test_sample_frames_and_files(sample_root):
    root, frames = sample_root
    assert [f.frame_id for f in frames] == ["boxes", "motorcycle", "planes", "sphere"]
    for f in frames:
        assert f.dataset == "sample" and f.left_path.is_file() and f.right_path.is_file() and f.gt.path.is_file()
        left, gt = f.load_left(), f.load_gt()
        assert left.dtype == np.uint8 and left.shape[:2] == gt.shape and gt.dtype == np.float32
        masks = f.load_masks(gt)
        assert f.ndisp % 16 == 0 and f.ndisp > np.nanmax(gt)
        if f.frame_id == "motorcycle":
            assert "noc" not in masks and f.meta["generated"] is False
        else:
            assert 0.8 < masks["noc"].mean() < 0.99 and f.meta["generated"] is True
    assert pickle.loads(pickle.dumps(frames)) == frames


def test_motorcycle_matches_scikit_image(sample_root):
    from skimage import data as skdata

    _, frames = sample_root
    f = {fr.frame_id: fr for fr in frames}["motorcycle"]
    left, right, disp = skdata.stereo_motorcycle()
    assert np.array_equal(f.load_left(), left) and np.array_equal(f.load_right(), right)
    gt = f.load_gt()
    bad = ~np.isfinite(disp)
    assert bad.sum() > 0  # scikit-image encodes unknown GT as +inf
    assert np.array_equal(np.isnan(gt), bad)
    assert np.array_equal(gt[~bad], disp[~bad].astype(np.float32))


def test_files_match_rendering_and_generation_is_deterministic(sample_root, tmp_path):
    root, frames = sample_root
    f = {fr.frame_id: fr for fr in frames}["boxes"]
    seed, shape = S.GENERATED["boxes"]
    r = S.render_scene("boxes", seed, shape)
    assert np.array_equal(f.load_left(), r["left"]) and np.array_equal(f.load_right(), r["right"])
    assert np.array_equal(f.load_gt(), r["gt"])
    assert np.array_equal(f.load_masks()["noc"], r["noc"])
    other = S.ensure_sample(tmp_path / "again", ["boxes"])
    for name in ("left.png", "right.png", "disp0GT.pfm", "noc.png"):
        assert (other / "boxes" / name).read_bytes() == (root / "boxes" / name).read_bytes()


def test_default_root_is_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CONFBENCH_CACHE", str(tmp_path))
    calls = []
    monkeypatch.setattr(S, "_write_frame", lambda folder, fid: calls.append((folder, fid)))
    with pytest.raises(DatasetError):  # the fake writer wrote nothing
        get_dataset("sample").frames(split="real")
    assert calls == [(tmp_path / S.FOLDER, "motorcycle")]


def test_splits_and_bad_split(sample_root):
    root, _ = sample_root
    ds = get_dataset("sample")
    assert [f.frame_id for f in ds.frames(root, split="generated")] == ["boxes", "planes", "sphere"]
    assert [f.frame_id for f in ds.frames(root, split="real")] == ["motorcycle"]
    with pytest.raises(DatasetError, match="unknown split"):
        ds.frames(root, split="testing")


def test_generation_is_atomic(tmp_path, monkeypatch):
    def boom(fid):
        raise RuntimeError("disk full")

    monkeypatch.setattr(S, "_frame_data", boom)
    with pytest.raises(RuntimeError):
        S.ensure_sample(tmp_path, ["planes"])
    assert list(tmp_path.iterdir()) == []  # no final folder and no temporary left behind


def test_incomplete_frame_is_regenerated(tmp_path, monkeypatch):
    made = []
    real = S._frame_data

    def small(fid):
        made.append(fid)
        d = real(fid) if fid == "motorcycle" else None
        return d

    monkeypatch.setattr(S, "_frame_data", small)
    (tmp_path / "motorcycle").mkdir()
    (tmp_path / "motorcycle" / "left.png").write_bytes(b"broken")  # a stale folder without meta.json
    S.ensure_sample(tmp_path, ["motorcycle"])
    assert made == ["motorcycle"]
    assert S._complete(tmp_path / "motorcycle")
    assert sorted(os.listdir(tmp_path)) == ["motorcycle"]
    S.ensure_sample(tmp_path, ["motorcycle"])  # complete now: not regenerated
    assert made == ["motorcycle"]


def test_a_frame_another_process_just_finished_is_not_removed(tmp_path, monkeypatch):
    """Two processes on a fresh cache: the frame the other one renames in between this one's check
    and its clean-up is kept (the same folder, not deleted and regenerated under a reader)."""
    real_complete = S._complete
    other = {}

    def complete(d):
        if not other:  # this process's first check: missing; the other process then finishes
            S._write_frame(tmp_path, "planes")
            (tmp_path / "planes" / "in-use").write_text("")  # marks the other process's folder
            other["done"] = True
            return False
        return real_complete(d)

    monkeypatch.setattr(S, "_complete", complete)
    S.ensure_sample(tmp_path, ["planes"])
    assert real_complete(tmp_path / "planes")
    assert (tmp_path / "planes" / "in-use").exists()
    assert sorted(os.listdir(tmp_path)) == ["planes"]
