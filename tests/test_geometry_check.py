"""Maps misread in geometry (mirrored, upside down, rotated, the right view's map given as the left
one) or in encoding (a x16 PNG read as x256) are refused before any results folder exists, on the
shared KITTI 2015 and MiddEval3 frames and on generated scenes; the correct maps of the same frames
pass (issue #33)."""
from pathlib import Path

import cv2
import numpy as np
import pytest

from confbench.cli import main
from confbench.inputs.matchers import compute_matcher
from confbench.io.pfm import write_pfm
from confbench.run.sanity import geometry_problem
from conftest import need_shared
from synth import make_folder_dataset

MISREAD = {
    "mirrored left-right": lambda d, r: d[:, ::-1],
    "upside down": lambda d, r: d[::-1],
    "rotated 180 degrees": lambda d, r: d[::-1, ::-1],
    "the RIGHT view's disparity": lambda d, r: r,
}


def _frames(kind: str, tmp: Path):
    """(dataset args, [(frame id, left, right, GT)]) of one source of real or generated frames."""
    from confbench.datasets import get_dataset

    if kind == "generated":
        root = make_folder_dataset(tmp / "gen", n=2, shape=(120, 160))
        args, ds, split = ["--dataset", "folder", "--root", str(root)], get_dataset("folder"), None
    elif kind == "kitti2015":
        root = need_shared("kitti2015")
        args, ds, split = ["--dataset", "kitti2015", "--root", str(root), "--frames", "000005_10,000046_10"], \
            get_dataset("kitti2015"), "training"
    else:
        root = need_shared("middlebury", "MiddEval3")
        args, ds, split = ["--dataset", "middlebury", "--root", str(root), "--split", "Q"], get_dataset("middlebury"), "Q"
    frames = ds.frames(root, split=split) if split else ds.frames(root)
    if kind == "kitti2015":
        frames = [f for f in frames if f.frame_id in ("000005_10", "000046_10")]
    out = []
    for fr in frames[:2]:
        left = cv2.imread(str(fr.left_path))[..., ::-1]
        right = cv2.imread(str(fr.right_path))[..., ::-1]
        out.append((fr.frame_id, left, right, fr.load_gt(), int(fr.ndisp or 192)))
    return args, out


def _write(folder: Path, frames, how):
    for fid, left, right, _, ndisp in frames:
        m = compute_matcher("sgbm", left, right, ndisp, with_right=True, with_stack=False)
        d = how(m.disparity, m.right_disparity)
        p = folder / f"{fid}.pfm"
        p.parent.mkdir(parents=True, exist_ok=True)
        write_pfm(p, np.ascontiguousarray(d, np.float32))


@pytest.fixture(scope="module", params=["generated", "kitti2015", "middlebury"])
def source(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp(request.param)
    args, frames = _frames(request.param, tmp)
    folders = {}
    for name, how in [("correct", lambda d, r: d), *MISREAD.items()]:
        folders[name] = tmp / name.replace(" ", "_").replace("'", "")
        _write(folders[name], frames, how)
    return args, folders


def _run(args, pred: Path, out: Path, capsys):
    rc = main(["run", *args, "--pred", f"x={pred}", "--inputs", "", "--methods", "da", "--reldepth", "none",
               "--out", str(out), "--quiet", "--no-plots", "--warmup", "0"])
    return rc, capsys.readouterr().err


@pytest.mark.parametrize("what", list(MISREAD))
def test_a_misread_geometry_is_refused_before_any_work(source, what, tmp_path, capsys):
    args, folders = source
    rc, err = _run(args, folders[what], tmp_path / "run", capsys)
    assert rc == 1 and f"the map looks {what}" in err and "--no-sanity-check" in err, err
    assert not (tmp_path / "run").exists()


def test_the_correct_maps_pass(source, tmp_path, capsys):
    args, folders = source
    rc, err = _run(args, folders["correct"], tmp_path / "run", capsys)
    assert rc == 0, err
    assert (tmp_path / "run" / "summary.csv").exists()


def test_an_encoding_misreading_is_refused_before_any_work(tmp_path, capsys):
    """A x16 PNG given as KITTI's x256 (values 16x too small): the scale check's refusal."""
    root = make_folder_dataset(tmp_path / "gen", n=1, shape=(120, 160))
    args, frames = ["--dataset", "folder", "--root", str(root)], _frames("generated", tmp_path)[1]
    fid, left, right, _, ndisp = frames[0]
    (tmp_path / "png16").mkdir()
    d = compute_matcher("sgbm", left, right, ndisp, with_right=False, with_stack=False).disparity
    cv2.imwrite(str(tmp_path / "png16" / f"{fid}.png"), np.round(np.nan_to_num(d) * 16).astype(np.uint16))
    rc, err = _run(args, tmp_path / "png16", tmp_path / "run", capsys)
    assert rc == 1 and "use scale=16" in err, err
    assert not (tmp_path / "run").exists()


def test_geometry_problem_is_none_without_enough_pixels():
    gt = np.full((5, 5), np.nan, np.float32)
    assert geometry_problem(np.ones((5, 5), np.float32), gt, "x") is None
