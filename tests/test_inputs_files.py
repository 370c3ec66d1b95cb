"""The `files` input source: a user's predictions on disk, and its errors."""
import cv2
import numpy as np
import pytest

from confbench.errors import ConfigError, FormatError, InputError
from confbench.frame import DispFile, Frame
from confbench.inputs.base import make_input

import confbench.inputs.predictions  # noqa: F401  (a broken import fails, never skips)
from confbench.io import write_disparity, write_pfm

H, W = 20, 30


def _disp(seed=0, lo=1.0, hi=60.0):
    rng = np.random.default_rng(seed)
    d = rng.uniform(lo, hi, (H, W)).astype(np.float32)
    d[0, :5] = np.nan
    return d


@pytest.fixture
def frame(tmp_path):
    img = np.random.default_rng(1).integers(0, 255, (H, W, 3), dtype=np.uint8)
    (tmp_path / "ds").mkdir()
    lp, rp = tmp_path / "ds" / "l.png", tmp_path / "ds" / "r.png"
    cv2.imwrite(str(lp), img)
    cv2.imwrite(str(rp), img)
    write_disparity(tmp_path / "ds" / "gt.png", _disp(9))
    return Frame(dataset="toy", frame_id="000001_10", left_path=lp, right_path=rp,
                 gt=DispFile(tmp_path / "ds" / "gt.png", fmt="kitti"))


def _src(root, **kw):
    return make_input({"name": "mynet", "type": "files", "root": str(root), **kw})


def test_reads_left_right_and_stack_files(tmp_path, frame):
    pred, right, stk = tmp_path / "pred", tmp_path / "right", tmp_path / "stk"
    d, r = _disp(2), _disp(3)
    write_disparity(pred / "000001_10.pfm", d)
    write_disparity(right / "000001_10.pfm", r)
    levels = [_disp(10 + k) for k in range(4)]
    for k, lv in enumerate(levels):
        write_disparity(stk / f"000001_10_s{k}.pfm", lv)
    src = _src(pred, right_root=str(right), stack_root=str(stk))
    m = src.provide(frame)
    np.testing.assert_array_equal(m.disparity, d)
    np.testing.assert_array_equal(m.right_disparity, r)
    np.testing.assert_array_equal(m.stack, np.stack(levels))
    assert m.disparity.dtype == np.float32 and m.stack.shape == (4, H, W)
    assert m.files["disparity"].endswith("000001_10.pfm") and m.files["right"].startswith(str(right))
    desc = src.describe()
    assert desc["type"] == "files" and desc["root"] == str(pred) and desc["stack_root"] == str(stk)
    # no stack anywhere and none asked for: None; a (4, H, W) npy stack in root is picked up
    assert _src(pred).provide(frame).stack is None
    np.save(pred / "000001_10_stack.npy", np.stack(levels))
    np.testing.assert_array_equal(_src(pred).provide(frame).stack, np.stack(levels))


def test_kitti_png_and_scaled_png(tmp_path, frame):
    pred = tmp_path / "pred"
    pred.mkdir()
    d = _disp(4)
    write_disparity(pred / "000001_10.png", d)  # KITTI uint16 x256
    got = _src(pred).provide(frame).disparity
    np.testing.assert_allclose(got, d, atol=0.5 / 256)
    # KITTI 2012 example style: whole pixels, 65535 invalid
    raw = np.where(np.isfinite(d), np.round(d), 65535).astype(np.uint16)
    cv2.imwrite(str(pred / "000001_10.png"), raw)
    got = _src(pred, fmt="png", scale=1, invalid=65535).provide(frame).disparity
    np.testing.assert_array_equal(np.isnan(got), ~np.isfinite(d))
    np.testing.assert_array_equal(got[np.isfinite(d)], np.round(d[np.isfinite(d)]))


def test_size_mismatch_names_file(tmp_path, frame):
    pred = tmp_path / "pred"
    write_pfm(pred / "000001_10.pfm", np.ones((H, W + 2), np.float32))
    with pytest.raises(InputError, match=r"000001_10\.pfm: disparity is 20x32 but frame toy/000001_10 is 20x30"):
        _src(pred).provide(frame)
    # the right map and the stack are checked too
    write_pfm(pred / "000001_10.pfm", np.ones((H, W), np.float32))
    write_pfm(tmp_path / "right" / "000001_10.pfm", np.ones((H - 1, W), np.float32))
    with pytest.raises(InputError, match="right disparity is 19x30"):
        _src(pred, right_root=str(tmp_path / "right")).provide(frame)
    np.save(pred / "000001_10_stack.npy", np.ones((4, H, W - 1), np.float32))
    with pytest.raises(InputError, match=r"stack .* has shape \(4, 20, 29\), expected \(4, 20, 30\)"):
        _src(pred).provide(frame)


def test_frame_without_images_uses_gt_shape(tmp_path, frame):
    pred = tmp_path / "pred"
    write_pfm(pred / "000001_10.pfm", np.ones((H, W + 1), np.float32))
    nofr = Frame(dataset="toy", frame_id="000001_10", left_path=None, right_path=None, gt=frame.gt)
    with pytest.raises(InputError, match="20x31 but frame"):
        _src(pred).provide(nofr)


def test_missing_frame_lists_tried_paths(tmp_path, frame):
    pred = tmp_path / "pred"
    pred.mkdir()
    write_pfm(pred / "000002_10.pfm", np.ones((H, W), np.float32))
    with pytest.raises(InputError, match=r"no disparity file for frame 000001_10 .*tried: .*000001_10\.pfm"):
        _src(pred).provide(frame)
    with pytest.raises(InputError, match="missing 000001_10_s2"):
        for k in (0, 1, 3):
            write_pfm(pred / f"000001_10_s{k}.pfm", np.ones((H, W), np.float32))
        write_pfm(pred / "000001_10.pfm", np.ones((H, W), np.float32))
        _src(pred).provide(frame)
    other = tmp_path / "nostack"
    other.mkdir()
    with pytest.raises(InputError, match="no stack for frame 000001_10"):
        _src(pred, stack_root=str(other)).provide(frame)


def test_all_invalid_and_bad_encodings(tmp_path, frame):
    pred = tmp_path / "pred"
    write_pfm(pred / "000001_10.pfm", np.full((H, W), np.inf, np.float32))
    with pytest.raises(InputError, match="no valid pixel"):
        _src(pred).provide(frame)
    (pred / "000001_10.pfm").unlink()
    # a colour-mapped visualisation saved as PNG
    jet = cv2.applyColorMap(np.random.default_rng(0).integers(0, 255, (H, W), dtype=np.uint8), cv2.COLORMAP_JET)
    cv2.imwrite(str(pred / "000001_10.png"), jet)
    with pytest.raises(FormatError, match="colour-mapped"):
        _src(pred).provide(frame)
    (pred / "000001_10.png").unlink()
    # RAFT-style negative disparity: refused, readable with negate
    d = _disp(5)
    np.save(pred / "000001_10.npy", -d)
    with pytest.raises(FormatError, match="negate"):
        _src(pred).provide(frame)
    np.testing.assert_array_equal(_src(pred, negate=True).provide(frame).disparity, d)


def test_spec_errors(tmp_path):
    with pytest.raises(ConfigError, match="needs a 'root'"):
        make_input({"type": "files", "name": "x"})
    with pytest.raises(ConfigError, match="does not exist"):
        make_input({"type": "files", "root": str(tmp_path / "nope")})
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['rott'\]"):
        make_input({"type": "files", "root": str(tmp_path), "rott": 1})
    s = make_input({"name": "IGEV-Stereo", "root": str(tmp_path)})  # type inferred from root
    assert s.kind == "files" and s.name == "IGEV-Stereo"


def test_matcher_cache_folder_reads_back_as_files(tmp_path, frame):
    """The cache uses the user layout: its folder is a valid `files` root."""
    rng = np.random.default_rng(3)
    tex = cv2.GaussianBlur(rng.random((64, 136)).astype(np.float32), (0, 0), 1.5)
    tex = np.repeat(((tex - tex.min()) / np.ptp(tex) * 255).astype(np.uint8)[..., None], 3, axis=2)
    cv2.imwrite(str(frame.left_path), tex[:, :128])
    cv2.imwrite(str(frame.right_path), tex[:, 8:])  # constant disparity 8
    frame = Frame(dataset="toy", frame_id="000001_10", left_path=frame.left_path, right_path=frame.right_path)
    cache = tmp_path / "cache"
    sg = make_input({"type": "sgbm", "name": "sgbm", "num_disparities": 16})
    computed = sg.provide(frame, cache_dir=cache)
    root = cache / "sgbm" / "toy"
    back = _src(root, right_root=str(root), right_pattern="{id}_right.pfm").provide(frame)
    np.testing.assert_array_equal(back.disparity, computed.disparity)
    np.testing.assert_array_equal(back.right_disparity, computed.right_disparity)
    np.testing.assert_array_equal(back.stack, computed.stack)
    assert abs(np.nanmedian(back.disparity) - 8) < 0.1 and np.isfinite(back.disparity).mean() > 0.7
