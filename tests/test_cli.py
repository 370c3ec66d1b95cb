"""The command line as a user meets it: subcommands, one-line errors with exit code 1, run -> table -> plot."""
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from confbench.cli import main

from synth import make_folder_dataset

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("cli"), n=2)


def test_methods_lists_families_and_provenance(capsys):
    assert main(["methods"]) == 0
    out = capsys.readouterr().out
    for fam in ("prior-guided:", "learned-onnx:", "hand-crafted:", "precomputed:"):
        assert fam in out
    for name in ("ddcv", "ddcv-ref", "ccnn", "lgc", "otb", "sednet-head", "sednet", "da", "lrc", "ucd", "dte"):
        assert f"  {name} " in out, name
    assert "provenance:" in out


def test_datasets_list_and_check(dataset, tmp_path, capsys):
    assert main(["datasets"]) == 0
    out = capsys.readouterr().out
    for n in ("kitti2012", "kitti2015", "middlebury", "middlebury-legacy", "eth3d", "sceneflow", "sample", "folder"):
        assert n in out
    assert main(["datasets", "check", "--dataset", "folder", "--root", str(dataset)]) == 0
    out = capsys.readouterr().out
    assert "2 frame(s)" in out and "layout OK" in out
    # break the layout: a right image missing -> every problem reported, exit 1
    broken = make_folder_dataset(tmp_path / "broken", n=2)
    (broken / "right" / "f001.png").unlink()
    assert main(["datasets", "check", "--dataset", "folder", "--root", str(broken)]) == 1
    out = capsys.readouterr().out
    assert "problem:" in out and "f001" in out


def test_expected_failures_are_one_line_errors(dataset, tmp_path, capsys):
    rc = main(["run", "--dataset", "folder", "--root", str(dataset), "--methods", "ddvc", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and "did you mean 'ddcv'" in err[0] and err[0].startswith("confbench: error:")
    assert main(["table", str(tmp_path / "nothing")]) == 1
    assert "no such folder; give the results folder 'confbench run' wrote" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["table", str(tmp_path / "empty")]) == 1
    assert "not a complete confbench results folder" in capsys.readouterr().err
    assert main(["datasets", "--dataset", "kitti2015", "--root", str(tmp_path / "missing")]) == 1   # checks
    assert "does not exist" in capsys.readouterr().err
    assert main(["run", "--dataset", "kitti2015", "--root", str(tmp_path / "missing")]) == 1
    assert "does not exist" in capsys.readouterr().err
    assert main(["run", "--dataset", "nope"]) == 1
    assert "unknown dataset 'nope'" in capsys.readouterr().err


def test_run_table_plot(dataset, tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", "--dataset", "folder", "--root", str(dataset), "--inputs", "sgbm", "--methods", "da,ddcv",
            "--reldepth", "simulated", "--out", str(out), "--quiet", "--param", "ddcv.sigma=3"]
    assert main(args) == 0
    printed = capsys.readouterr()
    assert "Table II" in printed.out and "Table III" in printed.out and "SIMULATED" in printed.out.upper()
    for f in ("run.json", "per_frame.csv", "summary.csv", "curves.npz", "tables/table2.md", "tables/table2.tex",
              "tables/table3.csv", "plots/roc.png", "plots/roc.pdf"):
        assert (out / f).exists(), f
    import json

    meta = json.loads((out / "run.json").read_text())
    assert meta["methods"]["ddcv"]["params"]["sigma"] == 3
    # the same command again resumes: nothing recomputed, the same numbers (every line, timings included:
    # a reused result keeps its stored time)
    before = {f: (out / f).read_text() for f in ("summary.csv", "per_frame.csv")}
    stored = sorted((p.name, p.stat().st_mtime_ns) for p in (out / "tasks").rglob("*.json"))
    capsys.readouterr()
    assert main(args[:-2] + ["--param", "ddcv.sigma=3"]) == 0
    assert {f: (out / f).read_text() for f in before} == before
    assert sorted((p.name, p.stat().st_mtime_ns) for p in (out / "tasks").rglob("*.json")) == stored
    capsys.readouterr()
    for f in ("tables/table2.md", "plots/roc.png"):
        (out / f).unlink()
    assert main(["table", str(out), "--format", "tex"]) == 0          # prints; writes nothing into the run
    assert r"\toprule" in capsys.readouterr().out and not (out / "tables" / "table2.md").exists()
    assert main(["table", str(out), "--out", str(tmp_path / "tabs")]) == 0
    assert (tmp_path / "tabs" / "table2.md").exists() and not (out / "tables" / "table2.md").exists()
    assert main(["plot", str(out)]) == 0
    assert (out / "plots" / "roc.png").exists()


def test_sample_end_to_end_ddcv_beats_random(tmp_path, capsys, monkeypatch):
    """`confbench run` on a reduced bundled sample: folder complete, DDCV beats a random confidence."""
    monkeypatch.setenv("CONFBENCH_CACHE", str(tmp_path / "cache"))
    from confbench.methods import register_method
    from test_runner import _random_conf

    register_method("_test_random", family="other", needs={"disparity"})(_random_conf)  # undone after the test

    out = tmp_path / "sample-run"
    rc = main(["run", "--dataset", "sample", "--frames", "planes,boxes", "--inputs", "sgbm",
               "--methods", "ddcv,_test_random", "--reldepth", "simulated", "--out", str(out), "--quiet", "--no-plots"])
    assert rc == 0
    sm = pd.read_csv(out / "summary.csv").set_index("method")
    assert sm.loc["ddcv", "n_frames"] == 2
    assert sm.loc["ddcv", "auc"] < sm.loc["_test_random", "auc"]


def test_thin_cli_entry():
    r = subprocess.run([sys.executable, str(ROOT / "cli.py"), "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and "confbench" in r.stdout
