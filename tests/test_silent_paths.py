"""Runs that used to end with rc 0 although they did not do what was asked (issue #22): each
test here failed on main da5978f."""
import json

import cv2
import numpy as np
import pytest

from confbench.cli import main
from confbench.io.pfm import read_pfm, write_pfm

from synth import make_folder_dataset

FRAMES = ("f000", "f001", "f002")


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("paths"), n=3)


def run_cli(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def preds(ds, folder, negative_share=0.0, crop=None):
    """GT + noise as PFM; ``negative_share`` of the valid pixels flipped negative (the left
    part of each row block); ``crop`` (h, w) keeps the top-left corner only."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(1)
    for fid in FRAMES:
        g = read_pfm(ds / "gt" / f"{fid}.pfm")
        d = np.where(np.isfinite(g), g, 5.0) + rng.normal(0, 0.5, g.shape).astype(np.float32)
        d = np.clip(d, 0.5, None).astype(np.float32)
        if negative_share:
            flat = d.reshape(-1)
            flat[: int(round(negative_share * flat.size))] *= -1
        if crop:
            d = d[: crop[0], : crop[1]]
        write_pfm(folder / f"{fid}.pfm", np.ascontiguousarray(d))
    return folder


BASE = ["--methods", "da", "--reldepth", "none", "--no-plots", "--quiet"]


def _run(ds, p, out, *extra, capsys):
    return run_cli(["run", "--dataset", "folder", "--root", str(ds), "--pred", f"net={p}", "--out", str(out),
                    *BASE, *extra], capsys)


def test_half_negative_prediction_is_refused_before_any_work(ds, tmp_path, capsys):
    p = preds(ds, tmp_path / "p", negative_share=0.5)
    out = tmp_path / "out"
    rc, stdout, err = _run(ds, p, out, capsys=capsys)
    assert rc == 1 and "f000.pfm" in err and "50 % of the valid disparities are negative" in err, err
    assert len(err.strip().splitlines()) == 1 and not (out / "tasks").exists()
    rc, _, err = _run(ds, p, tmp_path / "forced", "--no-sanity-check", capsys=capsys)
    assert rc == 0, err
    meta = json.loads((tmp_path / "forced" / "run.json").read_text())
    assert any("are negative" in o for o in meta["overrides"])


def test_a_few_negative_pixels_warn_everywhere(ds, tmp_path, capsys):
    p = preds(ds, tmp_path / "p", negative_share=0.004)
    out = tmp_path / "out"
    rc, _, err = _run(ds, p, out, capsys=capsys)
    assert rc == 0, err
    assert "negative disparities on 3 of 3 frame(s)" in err
    meta = json.loads((out / "run.json").read_text())
    assert any("negative disparities on 3 of 3" in w for w in meta["warnings"])
    assert "negative disparities on 3 of 3" in (out / "tables" / "table2.md").read_text()


def test_cropped_prediction_is_refused_before_any_work(ds, tmp_path, capsys):
    p = preds(ds, tmp_path / "p", crop=(64, 96))   # like a 352x1216 KITTI crop of 375x1242
    out = tmp_path / "out"
    rc, stdout, err = _run(ds, p, out, capsys=capsys)
    assert rc == 1 and "prediction is 64x96 but the frame (its GT) is 72x104" in err and "crop" in err, err
    assert "f000.pfm" in err and not (out / "tasks").exists() and stdout == ""


def test_dataset_input_names_resolve_to_builtins_or_stop(ds, tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'methods = ["da"]\nreldepth = "none"\n[[datasets]]\nname = "folder"\nroot = "{ds}"\n'
                   f'limit = 1\ninputs = ["sgbm", "bm"]\n')
    rc, _, err = run_cli(["run", "--config", str(cfg), "--out", str(tmp_path / "o"), "--no-plots", "--quiet"], capsys)
    assert rc == 0, err
    meta = json.loads((tmp_path / "o" / "run.json").read_text())
    assert [i["name"] for i in meta["inputs"]] == ["sgbm", "bm"]
    assert {t["input"] for t in meta["manifest"]} == {"sgbm", "bm"}
    cfg.write_text(cfg.read_text().replace('"bm"]', '"sgmb"]') + '[[inputs]]\nname = "sgbm"\n')
    rc, _, err = run_cli(["run", "--config", str(cfg), "--out", str(tmp_path / "o2"), "--no-plots"], capsys)
    assert rc == 1 and "asks for input 'sgmb'" in err and "sgbm" in err and "adcensus" in err, err


def test_a_method_named_explicitly_that_cannot_run_fails(ds, tmp_path, capsys):
    # lrc needs a right-view disparity: a files input without --pred-right cannot give it
    p = preds(ds, tmp_path / "p")
    args = ["run", "--dataset", "folder", "--root", str(ds), "--pred", f"net={p}", "--methods", "da,lrc",
            "--reldepth", "none", "--no-plots", "--quiet"]
    rc, stdout, err = run_cli(args + ["--out", str(tmp_path / "a")], capsys)
    assert rc == 1 and "asked for by name could not run" in err and "lrc" in err and "right_disparity" in err, err
    assert "Table II" not in stdout
    rc, stdout, err = run_cli(args + ["--out", str(tmp_path / "a"), "--keep-going"], capsys)
    assert rc == 0 and "not run (accepted with --keep-going): lrc" in err


def test_auto_methods_that_do_not_apply_take_one_line(ds, tmp_path, capsys):
    rc, _, err = run_cli(["run", "--dataset", "folder", "--root", str(ds), "--inputs", "sgbm", "--limit", "1",
                          "--reldepth", "none", "--out", str(tmp_path / "auto"), "--no-plots", "--quiet"], capsys)
    assert rc == 0, err
    lines = [l for l in err.splitlines() if "did not apply" in l or l.startswith("not run:")]
    assert len(lines) == 1 and "(need 'cost_volume')" in lines[0], err


def test_explicit_prior_method_with_an_unreadable_prior_fails_before_work(ds, tmp_path, capsys):
    prior = tmp_path / "prior"   # colour-mapped PNG priors (3 channels), as a DAv2 script writes them
    prior.mkdir()
    for fid in FRAMES:
        g = read_pfm(ds / "gt" / f"{fid}.pfm")
        u8 = np.nan_to_num(g / np.nanmax(g) * 255).astype(np.uint8)
        cv2.imwrite(str(prior / f"{fid}.png"), cv2.applyColorMap(u8, cv2.COLORMAP_PLASMA))
    out = tmp_path / "out"
    rc, _, err = run_cli(["run", "--dataset", "folder", "--root", str(ds), "--inputs", "sgbm", "--methods", "ddcv",
                          "--reldepth", f"files:{prior}", "--out", str(out), "--no-plots", "--quiet"], capsys)
    assert rc == 1 and "ddcv need the relative-depth prior" in err and "f000.png" in err, err
    assert not (out / "tasks").exists()
