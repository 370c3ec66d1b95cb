"""Predictions as networks write them, padded (PSMNet / GwcNet top+right, IGEV / RAFT InputPadder
split and split-bottom, np.pad bottom+right): `crop=` undoes the padding to the same numbers as the
unpadded maps; `crop=auto` picks the convention from the GT and says which; without the option the
run is refused before any work with the option named (not with advice to skip)."""
import json
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from confbench.cli import main
from confbench.errors import InputError
from confbench.inputs.padding import CONVENTIONS, choose, offsets, padded, unpad
from confbench.io.pfm import read_pfm, write_pfm
from synth import make_folder_dataset

SHAPE = (72, 104)
PAD = (9, 6)        # 81 x 110 (a KITTI-like uneven padding)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    base = tmp_path_factory.mktemp("pad")
    ds = make_folder_dataset(base / "ds", n=3, shape=SHAPE)
    rng = np.random.default_rng(5)
    plain = base / "plain"
    plain.mkdir()
    folders = {}
    for gt_path in sorted((ds / "gt").glob("*.pfm")):
        gt = read_pfm(gt_path)
        pred = np.where(np.isfinite(gt), gt + rng.normal(0, 0.3, gt.shape), 5.0).astype(np.float32)
        pred = np.clip(pred, 0.5, None)
        write_pfm(plain / gt_path.name, pred)
        for conv in CONVENTIONS:
            r, c = offsets(conv, *PAD)
            big = rng.uniform(0.5, 60, (SHAPE[0] + PAD[0], SHAPE[1] + PAD[1])).astype(np.float32)  # padding garbage
            big[r:r + SHAPE[0], c:c + SHAPE[1]] = pred
            folders.setdefault(conv, base / conv).mkdir(exist_ok=True)
            write_pfm(folders[conv] / gt_path.name, big)
    return ds, plain, folders


def _run(ds, pred, out, *extra):
    return main(["run", "--dataset", "folder", "--root", str(ds), "--pred", pred, "--methods", "da,var",
                 "--inputs", "", "--reldepth", "none", "--out", str(out), "--quiet", "--no-plots", "--warmup", "0",
                 *extra])


def _numbers(out: Path) -> pd.DataFrame:
    s = pd.read_csv(out / "summary.csv")
    return s[["dataset", "method", "auc", "opt_auc", "input_epe", "n_pixels"]].reset_index(drop=True)


@pytest.fixture(scope="module")
def reference(data, tmp_path_factory):
    ds, plain, _ = data
    out = tmp_path_factory.mktemp("ref") / "run"
    assert _run(ds, f"net={plain}", out) == 0
    return _numbers(out)


@pytest.mark.parametrize("conv", CONVENTIONS)
def test_crop_gives_the_unpadded_numbers(data, reference, conv, tmp_path):
    ds, _, folders = data
    out = tmp_path / "run"
    assert _run(ds, f"net={folders[conv]}:crop={conv}", out) == 0
    pd.testing.assert_frame_equal(_numbers(out), reference, check_exact=False, rtol=0, atol=1e-9)


@pytest.mark.parametrize("conv", ["top-right", "split", "split-bottom"])
def test_crop_auto_picks_the_convention_and_says_so(data, reference, conv, tmp_path):
    ds, _, folders = data
    out = tmp_path / "run"
    assert _run(ds, f"net={folders[conv]}:crop=auto", out) == 0
    pd.testing.assert_frame_equal(_numbers(out), reference, check_exact=False, rtol=0, atol=1e-9)
    meta = json.loads((out / "run.json").read_text())
    assert any(f"crop=auto chose '{conv}'" in n for n in meta["notes"]), meta["notes"]


def test_without_the_option_the_refusal_names_it_before_any_work(data, tmp_path, capsys):
    ds, _, folders = data
    out = tmp_path / "run"
    assert _run(ds, f"net={folders['top-right']}", out) == 1
    err = capsys.readouterr().err
    assert "looks padded (9 extra rows, 6 extra columns" in err and "crop=auto" in err, err
    assert "--skip-missing" not in err
    assert not out.exists()


def test_a_typo_in_the_convention_is_refused(data, tmp_path, capsys):
    ds, _, folders = data
    assert _run(ds, f"net={folders['split']}:crop=splitt", tmp_path / "run") == 1
    assert "crop='splitt' is not one of" in capsys.readouterr().err


def test_auto_refuses_what_no_convention_explains():
    rng = np.random.default_rng(0)
    gt = rng.uniform(1, 50, (40, 60)).astype(np.float32)
    noise = rng.uniform(1, 50, (44, 66)).astype(np.float32)       # not a padded map of this GT
    with pytest.raises(InputError, match="no padding convention brings the map near the GT"):
        choose(noise, gt, "x")
    flat = np.full((44, 66), 7.0, np.float32)                      # every crop fits as well as any other
    with pytest.raises(InputError, match="cannot tell the padding apart"):
        choose(flat, np.full((40, 60), 7.0, np.float32), "x")


def test_padding_arithmetic_matches_the_public_padders():
    # InputPadder (RAFT / IGEV): pad_ht = (((ht // 32) + 1) * 32 - ht) % 32, sintel [wd//2, wd-wd//2, ht//2, ht-ht//2]
    ht, wd = 375, 1242
    pad_ht, pad_wd = (((ht // 32) + 1) * 32 - ht) % 32, (((wd // 32) + 1) * 32 - wd) % 32
    assert padded((ht + pad_ht, wd + pad_wd), (ht, wd)) == (pad_ht, pad_wd) == (9, 6)
    assert offsets("split", pad_ht, pad_wd) == (pad_ht // 2, pad_wd // 2)
    assert offsets("split-bottom", pad_ht, pad_wd) == (0, pad_wd // 2)
    # PSMNet's KITTI test: top_pad = 384 - 375, right_pad = 1248 - 1242
    assert offsets("top-right", 384 - 375, 1248 - 1242) == (9, 0)
    d = np.arange(384 * 1248, dtype=np.float32).reshape(384, 1248)
    assert unpad(d, (375, 1242), "top-right")[0, 0] == d[9, 0]
    assert padded((375, 1242), (375, 1242)) is None and padded((500, 1242), (375, 1242)) is None


@pytest.mark.parametrize("conv, padded_shape", [("top-right", (384, 1248)), ("split", (384, 1248)),
                                                ("split-bottom", (384, 1248))])
def test_real_kitti_predictions_padded_as_networks_write_them(conv, padded_shape, tmp_path, capsys):
    """The shared KITTI 2015 frame with SGBM's map padded as PSMNet / GwcNet (top-right, 384x1248) and
    IGEV's InputPadder (split / split-bottom, to a multiple of 32) write it: crop=<convention> and
    crop=auto give the unpadded map's numbers exactly; without the option the refusal names it."""
    from conftest import need_shared
    from confbench.inputs.matchers import compute_matcher

    kitti = need_shared("kitti2015")
    fid = "000046_10"
    left = cv2.imread(str(kitti / "training" / "image_2" / f"{fid}.png"))[..., ::-1]
    right = cv2.imread(str(kitti / "training" / "image_3" / f"{fid}.png"))[..., ::-1]
    d = compute_matcher("sgbm", left, right, 192, with_right=False, with_stack=False).disparity
    h, w = d.shape
    r, c = offsets(conv, padded_shape[0] - h, padded_shape[1] - w)
    big = np.random.default_rng(0).uniform(0.5, 80, padded_shape).astype(np.float32)
    big[r:r + h, c:c + w] = np.nan_to_num(d, nan=0.0)
    plain, padded_dir = tmp_path / "plain", tmp_path / "padded"
    plain.mkdir()
    padded_dir.mkdir()
    write_pfm(plain / f"{fid}.pfm", np.where(np.isfinite(d), d, np.inf).astype(np.float32))
    write_pfm(padded_dir / f"{fid}.pfm", np.where(big > 0, big, np.inf).astype(np.float32))
    args = ["run", "--dataset", "kitti2015", "--root", str(kitti), "--frames", fid, "--inputs", "", "--methods",
            "da,var", "--reldepth", "none", "--quiet", "--no-plots", "--warmup", "0"]
    assert main(args + ["--pred", f"net={plain}", "--out", str(tmp_path / "ref")]) == 0
    ref = _numbers(tmp_path / "ref")
    out = tmp_path / conv
    assert main(args + ["--pred", f"net={padded_dir}:crop={conv}", "--out", str(out)]) == 0
    pd.testing.assert_frame_equal(_numbers(out), ref, check_exact=False, rtol=0, atol=1e-9)
    capsys.readouterr()
    # auto: the right convention, or (split-bottom vs bottom-right differ by 3 columns on KITTI's
    # smooth rows) a refusal that names the right one among the two it cannot tell apart; never a wrong one
    rc = main(args + ["--pred", f"net={padded_dir}:crop=auto", "--out", str(tmp_path / "auto")])
    err = capsys.readouterr().err
    if conv in ("top-right", "split"):
        assert rc == 0, err
        pd.testing.assert_frame_equal(_numbers(tmp_path / "auto"), ref, check_exact=False, rtol=0, atol=1e-9)
    else:
        assert rc == 0 or ("cannot tell the padding apart" in err and f"crop={conv}" in err), err
        if rc == 0:
            pd.testing.assert_frame_equal(_numbers(tmp_path / "auto"), ref, check_exact=False, rtol=0, atol=1e-9)
    assert main(args + ["--pred", f"net={padded_dir}", "--out", str(tmp_path / "no")]) == 1
    err = capsys.readouterr().err
    assert "looks padded" in err and "crop=auto" in err and not (tmp_path / "no").exists()
