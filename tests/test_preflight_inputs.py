"""Every input file is validated before any work (issue #33): an option typo, an encoding that
cannot be the declared format and a map with no valid pixel are one-line errors naming the file,
the problem and the fix, and no results folder is written."""
from pathlib import Path

import cv2
import numpy as np
import pytest

from confbench.cli import main
from confbench.io.pfm import read_pfm, write_pfm
from synth import make_folder_dataset


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    base = tmp_path_factory.mktemp("pre")
    ds = make_folder_dataset(base / "ds", n=2)
    for name in ("nan", "u8", "good"):
        (base / name).mkdir()
    for g in sorted((ds / "gt").glob("*.pfm")):
        gt = read_pfm(g)
        write_pfm(base / "nan" / g.name, np.full(gt.shape, np.nan, np.float32))
        write_pfm(base / "good" / g.name, np.nan_to_num(gt, nan=1.0) + 0.25)
        cv2.imwrite(str(base / "u8" / f"{g.stem}.png"), np.clip(np.nan_to_num(gt) * 4, 0, 255).astype(np.uint8))
    return base, ds


@pytest.mark.parametrize("pred, words", [
    ("nan", ["nan/f000.pfm: no valid pixel", "check the file and its options"]),
    ("u8:fmt=kitti", ["u8/f000.png: KITTI disparity PNGs are 16-bit", "fmt='png' with an explicit scale"]),
    ("good:fmt=pngg", ["fmt='pngg' is not a format; did you mean fmt=png?"]),
])
def test_unreadable_inputs_are_refused_before_any_work(data, pred, words, tmp_path, capsys):
    base, ds = data
    out = tmp_path / "run"
    rc = main(["run", "--dataset", "folder", "--root", str(ds), "--pred", f"x={base / pred}", "--inputs", "",
               "--methods", "da", "--reldepth", "none", "--out", str(out), "--quiet", "--no-plots"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and err[0].startswith("confbench: error:"), err
    for w in words:
        assert w in err[0], err[0]
    assert not out.exists()


def test_the_readable_maps_of_the_same_frames_pass(data, tmp_path):
    base, ds = data
    assert main(["run", "--dataset", "folder", "--root", str(ds), "--pred", f"x={base / 'good'}", "--inputs", "",
                 "--methods", "da", "--reldepth", "none", "--out", str(tmp_path / "run"), "--quiet", "--no-plots"]) == 0
    assert Path(tmp_path / "run" / "summary.csv").exists()
