"""Meeting the field's files where they are (issue #23): a layout found without --dataset, and
IGEV's demo folders (a jet PNG beside each raw .npy) read raw, saying so."""
import json

import cv2
import numpy as np
import pytest

from confbench.cli import main
from confbench.errors import ConfigError
from confbench.io.pfm import read_pfm

from synth import make_folder_dataset


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("fc"), n=2)


def test_root_without_dataset_detects_the_layout_and_says_which(ds, tmp_path, capsys):
    rc = main(["run", "--root", str(ds), "--inputs", "sgbm", "--methods", "da", "--reldepth", "none",
               "--out", str(tmp_path / "o"), "--no-plots", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "folder layout detected (2 frames)" in err
    meta = json.loads((tmp_path / "o" / "run.json").read_text())
    assert meta["config"]["datasets"][0]["name"] == "folder"
    assert any("layout detected" in n for n in meta["notes"])


def test_root_with_no_known_layout_is_a_clear_error(tmp_path):
    from confbench.datasets.detect import detect_dataset

    (tmp_path / "x").mkdir()
    with pytest.raises(ConfigError, match="no known dataset layout .* pass --dataset NAME"):
        detect_dataset(tmp_path / "x")


def test_igev_demo_folder_reads_the_raw_npy_and_says_so(ds, tmp_path, capsys):
    p = tmp_path / "igev"
    p.mkdir()
    for fid in ("f000", "f001"):
        g = read_pfm(ds / "gt" / f"{fid}.pfm")
        d = np.where(np.isfinite(g), g, 5.0).astype(np.float32) + 0.3
        np.save(p / f"{fid}.npy", d)
        u8 = np.clip(d / d.max() * 255, 0, 255).astype(np.uint8)
        cv2.imwrite(str(p / f"{fid}.png"), cv2.applyColorMap(u8, cv2.COLORMAP_JET))
    rc = main(["run", "--dataset", "folder", "--root", str(ds), "--pred", f"igev={p}", "--methods", "da",
               "--reldepth", "none", "--out", str(tmp_path / "o"), "--no-plots", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "the raw .npy maps are read, not the colour-mapped visualisations" in err
    pf = __import__("pandas").read_csv(tmp_path / "o" / "per_frame.csv")
    assert set(pf.input_file.dropna().map(lambda s: s.rsplit(".", 1)[-1])) == {"npy"}
    # two raw candidates stay ambiguous: refused with the list
    for fid in ("f000", "f001"):
        (p / f"{fid}.png").unlink()
        np.savez(p / f"{fid}.npz", disparity=np.load(p / f"{fid}.npy"))
    rc = main(["run", "--dataset", "folder", "--root", str(ds), "--pred", f"igev={p}", "--methods", "da",
               "--reldepth", "none", "--out", str(tmp_path / "o2"), "--no-plots", "--quiet"])
    assert rc == 1 and "files match frame" in capsys.readouterr().err
