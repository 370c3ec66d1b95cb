"""Colour-mapped priors (OpenCV colour maps, as Depth Anything V2's run.py writes them) decode
exactly to the uint8 values they came from, and give the same DDCV numbers (issue #23)."""
import cv2
import numpy as np
import pandas as pd
import pytest

from confbench.cli import main
from confbench.errors import ConfigError, FormatError
from confbench.io.pfm import read_pfm
from confbench.reldepth.colormap import COLORMAPS, ambiguity, decode

from synth import make_folder_dataset

FRAMES = ("f000", "f001")


CYCLIC = {"hsv", "twilight"}   # 0 and 255 share a colour


@pytest.mark.parametrize("name", sorted(COLORMAPS))
def test_every_opencv_map_inverts_to_its_values(name):
    v = np.arange(256, dtype=np.uint8).reshape(16, 16)
    if name in CYCLIC:
        with pytest.raises(FormatError, match="cannot be recovered"):
            decode(cv2.applyColorMap(v, COLORMAPS[name]), name)
        v = np.arange(1, 255, dtype=np.uint8).reshape(2, 127)
    img = cv2.applyColorMap(v, COLORMAPS[name])
    d = decode(img, name)
    shared = {x for g in ambiguity(name) for x in g}
    exact = ~np.isin(v, sorted(shared))
    np.testing.assert_array_equal(d[exact], v[exact].astype(np.float32))
    assert np.abs(d - v).max() <= 0.5   # a colour two values share decodes to their mean


def test_colours_outside_the_map_and_unknown_maps_are_refused():
    img = cv2.applyColorMap(np.full((4, 4), 100, np.uint8), cv2.COLORMAP_PLASMA)
    img[0, 0] = (1, 2, 3)
    with pytest.raises(FormatError, match="1 of 16 pixels have colours that are not in OpenCV's 'plasma' map"):
        decode(img, "plasma")
    with pytest.raises(ConfigError, match="unknown colour map 'plasmaa'.*plasma"):
        decode(img, "plasmaa")


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("cmap"), n=2)


def _priors(ds, root):
    """uint8 min-max priors (larger = closer, from the GT plus noise) as grey PNG and as PLASMA PNG."""
    raw, col = root / "raw", root / "plasma"
    raw.mkdir(parents=True)
    col.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for fid in FRAMES:
        g = read_pfm(ds / "gt" / f"{fid}.pfm")
        r = np.where(np.isfinite(g), g, np.nanmin(g)) + rng.normal(0, 0.3, g.shape)
        u8 = np.round(255 * (r - r.min()) / (r.max() - r.min())).astype(np.uint8)
        cv2.imwrite(str(raw / f"{fid}.png"), u8)
        cv2.imwrite(str(col / f"{fid}.png"), cv2.applyColorMap(u8, cv2.COLORMAP_PLASMA))
    return raw, col


def test_plasma_prior_folder_gives_the_raw_maps_ddcv_numbers(ds, tmp_path, capsys):
    raw, col = _priors(ds, tmp_path)
    base = ["run", "--dataset", "folder", "--root", str(ds), "--inputs", "sgbm", "--methods", "ddcv,ddcv-ref",
            "--no-plots", "--quiet"]
    assert main(base + ["--reldepth", f"files:{raw}", "--out", str(tmp_path / "a")]) == 0
    assert main(base + ["--reldepth", f"files:{col}:colormap=plasma", "--out", str(tmp_path / "b")]) == 0
    a, b = (pd.read_csv(tmp_path / x / "per_frame.csv") for x in "ab")
    cols = ["frame", "method", "auc", "opt_auc", "n_eval"]
    assert (a[a.method != "optimal"].status == "ok").all()
    pd.testing.assert_frame_equal(a[cols], b[cols], check_exact=True)
    # without colormap= the colour PNG is refused before any work, with the fix named
    rc = main(base + ["--reldepth", f"files:{col}", "--out", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert rc == 1 and "colormap=plasma" in err and not (tmp_path / "c" / "tasks").exists()
