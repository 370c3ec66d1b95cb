"""Confidence maps out (issue #33): `--save-confidence DIR[:fmt=...]` writes every method's map of
every frame with a manifest; reading them back with `precomputed` gives the same AUCs (pfm / npy
exactly, to 1e-9; png16 within its quantisation), and a resumed run writes the maps it lacks."""
import json
from pathlib import Path

import pandas as pd
import pytest

from confbench.cli import main
from synth import make_folder_dataset

METHODS = ("da", "var", "ddcv")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("conf") / "ds", n=2)


def _run(ds, out, *extra):
    return main(["run", "--dataset", "folder", "--root", str(ds), "--inputs", "sgbm", "--methods", ",".join(METHODS),
                 "--reldepth", "simulated", "--out", str(out), "--quiet", "--no-plots", "--warmup", "0", *extra])


def _read_back(ds, maps: Path, manifest: dict, out: Path, invalid=None, protocol="default") -> pd.DataFrame:
    roots = {e["method"]: (maps / e["file"]).parent for e in manifest["maps"]}
    methods = "".join(
        f'[[methods]]\nname = "precomputed"\nlabel = "{m}-file"\ninput = "sgbm"\nparams = {{ root = "{roots[m]}"'
        + (f", invalid = {invalid}" if invalid is not None else "") + " }\n\n" for m in METHODS)
    cfg = out.parent / f"{out.name}.toml"
    cfg.write_text(f'reldepth = "none"\nprotocol = "{protocol}"\n\n[[datasets]]\nname = "folder"\nroot = "{ds}"\n\n'
                   f'[[inputs]]\nname = "sgbm"\n\n{methods}')
    assert main(["run", "--config", str(cfg), "--out", str(out), "--quiet", "--no-plots", "--warmup", "0"]) == 0
    return pd.read_csv(out / "summary.csv")


def _aucs(summary: pd.DataFrame, suffix="") -> dict:
    return {m: float(summary.loc[summary.method == m + suffix, "auc"].iloc[0]) for m in METHODS}


@pytest.mark.parametrize("fmt", ["pfm", "npy"])
def test_maps_read_back_give_the_same_aucs(dataset, tmp_path, fmt):
    maps = tmp_path / "maps"
    assert _run(dataset, tmp_path / "run", "--save-confidence", f"{maps}:fmt={fmt}") == 0
    manifest = json.loads((maps / "manifest.json").read_text())
    assert manifest["format"] == fmt and len(manifest["maps"]) == len(METHODS) * 2
    assert all((maps / e["file"]).is_file() and not Path(e["file"]).is_absolute() for e in manifest["maps"])
    ref = _aucs(pd.read_csv(tmp_path / "run" / "summary.csv"))
    back = _aucs(_read_back(dataset, maps, manifest, tmp_path / "back"), "-file")
    for m in METHODS:
        assert abs(back[m] - ref[m]) <= 1e-9, (m, back[m], ref[m])


def test_png16_round_trip_within_its_quantisation(dataset, tmp_path):
    """Per-frame min-max PNGs (as AUC.py reads them): the same ranking within each frame, so a
    per-image protocol's AUCs agree within the quantisation (a pooled one compares across frames)."""
    maps = tmp_path / "maps"
    assert _run(dataset, tmp_path / "run", "--save-confidence", f"{maps}:fmt=png16", "--protocol", "laf") == 0
    manifest = json.loads((maps / "manifest.json").read_text())
    e = manifest["maps"][0]
    assert e["min"] is not None and e["max"] >= e["min"] and e["file"].endswith(".png")
    ref = _aucs(pd.read_csv(tmp_path / "run" / "summary.csv"))
    back = _aucs(_read_back(dataset, maps, manifest, tmp_path / "back", invalid=0, protocol="laf"), "-file")
    for m in METHODS:    # 65534 levels per frame: ties may merge, so equal within a small margin
        assert abs(back[m] - ref[m]) <= 1e-3 * max(abs(ref[m]), 1.0), (m, back[m], ref[m])


def test_a_resumed_run_writes_the_maps_it_lacks(dataset, tmp_path):
    out, maps = tmp_path / "run", tmp_path / "maps"
    assert _run(dataset, out) == 0
    before = pd.read_csv(out / "summary.csv")
    assert _run(dataset, out, "--save-confidence", str(maps)) == 0      # results reused, maps computed
    manifest = json.loads((maps / "manifest.json").read_text())
    assert len(manifest["maps"]) == len(METHODS) * 2
    pd.testing.assert_frame_equal(before.drop(columns=["ms_per_mp"]),
                                  pd.read_csv(out / "summary.csv").drop(columns=["ms_per_mp"]))


def test_a_bad_format_is_refused(dataset, tmp_path, capsys):
    assert _run(dataset, tmp_path / "run", "--save-confidence", f"{tmp_path}/m:fmt=png8") == 1
    assert "fmt='png8' is not one of pfm, npy, png16" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
