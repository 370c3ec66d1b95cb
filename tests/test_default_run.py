"""The README's own no-argument `confbench run`, and what its results folder promises (issues #22, #23).

One real `python -m confbench run` (no argument at all: the bundled sample, sgbm + bm, the default
run's method set, the best offline prior = simulated here) in a fresh working directory, shared by
the tests of this module: the folder's files, the console (at most 40 lines, Table II within 100
columns), `methods = "auto"` and its exclusions (its own run), the bootstrap intervals in the
tables, the report's numbers against summary.csv / per_frame.csv, and `confbench summarize`
rebuilding the CSVs from the task files.
"""
import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from confbench.cli import main

from confbench.results.compare import TIMING_COLUMNS as TIMING  # noqa: E402


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("noarg")
    env = {k: v for k, v in os.environ.items() if k not in ("CONFBENCH_MODELS", "CONFBENCH_RELDEPTH_MODEL")}
    env["CONFBENCH_CACHE"] = str(cwd / "cache")   # a fresh user: no model in the cache
    r = subprocess.run([sys.executable, "-m", "confbench", "run"], cwd=cwd, env=env, capture_output=True, text=True)
    runs = sorted((cwd / "confbench-runs").glob("*")) if (cwd / "confbench-runs").is_dir() else []
    return r, (runs[0] if len(runs) == 1 else None)


def test_no_argument_run_writes_the_promised_folder(default_run):
    r, out = default_run
    assert r.returncode == 0, r.stderr[-3000:]
    assert out is not None and out.name.startswith("sample-")
    assert "Table II" in r.stdout and "Table III" in r.stdout
    assert "relative depth simulated from ground truth" in r.stderr   # said loudly
    for f in ("run.json", "per_frame.csv", "summary.csv", "curves.npz", "tables/table2.md", "tables/table2.tex",
              "tables/table2.csv", "tables/table3.md", "tables/table3.tex", "tables/table3.csv", "plots/roc.png",
              "plots/roc.pdf"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "complete" and meta["reldepth_simulated"] is True
    assert [i["name"] for i in meta["inputs"]] == ["sgbm", "bm"] if isinstance(meta["inputs"], list) and \
        isinstance(meta["inputs"][0], dict) else sorted(meta["inputs"]) == ["bm", "sgbm"]
    sm = pd.read_csv(out / "summary.csv")
    assert set(sm.dataset) == {"sample"} and set(sm.input) == {"sgbm", "bm"}
    assert "relative depth simulated from ground truth" in (out / "tables" / "table2.md").read_text()


AUTO_EXCLUDED_FAMILIES = {"precomputed"}


def test_no_argument_run_is_the_default_set_said_in_one_line_and_short(default_run):
    from confbench.config.flags import DEFAULT_RUN_METHODS

    r, out = default_run
    meta = json.loads((out / "run.json").read_text())
    assert meta["method_order"] == list(DEFAULT_RUN_METHODS)
    assert any(n.startswith("default run:") for n in meta["notes"])
    assert sum("default run:" in line for line in r.stderr.splitlines()) == 1
    # lines as a terminal shows them: a progress bar redraws its line with \r
    shown = [seg.split("\r")[-1] for seg in (r.stdout + r.stderr).split("\n")]
    shown = [line for line in shown if line.strip()]
    assert len(shown) <= 40, "\n".join(shown)
    table = r.stdout.split("Table III")[0]
    assert all(len(line) <= 100 for line in table.splitlines()), table
    for col in ("CCNN", "LGC", "OTB", "SEDNet", "DDCV", "best other", "optimal"):
        assert col in table
    assert r.stdout.strip().splitlines()[-1].startswith(f"results: confbench-runs/{out.name}")


@pytest.fixture(scope="module")
def auto_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("auto") / "run"
    assert main(["run", "--methods", "auto", "--limit", "1", "--out", str(out), "--no-plots", "--quiet"]) == 0
    return out


def test_methods_auto_runs_what_it_can_and_excludes_by_name_only_variants(auto_run):
    """Every method whose inputs the run has, except those asked for by name only: the int8 and
    Pandora variants, precomputed maps, the generic `onnx` runner."""
    out = auto_run
    meta = json.loads((out / "run.json").read_text())
    ran = set(pd.read_csv(out / "summary.csv").method) - {"optimal"}
    from confbench.methods import METHODS, method_names

    every = set(method_names())
    by_name_only = {m for m in every if m.endswith("-int8") or m.startswith("pandora-") or m == "onnx"
                    or METHODS.get(m).family in AUTO_EXCLUDED_FAMILIES}
    assert {"ccnn-int8", "lgc-int8", "otb-int8", "onnx", "precomputed", "sednet"} <= by_name_only
    assert not (ran & by_name_only), ran & by_name_only
    assert not (set(meta["methods"]) & by_name_only)   # not even planned
    # all that sgbm/bm + a prior + images can feed ran, in every family that applies
    hand = {"da", "ds", "mdd", "med", "var", "dvar", "rng", "dvm", "dtd", "db", "dlb", "lrc", "ucd", "dte", "tex"}
    assert hand | {"ddcv", "ddcv-ref", "ccnn", "lgc", "otb", "sednet-head", "zsad"} <= ran
    # methods whose input the matchers cannot give (cost volumes, PSMNet's softmax) did not run
    cost = {m for m in every if METHODS.get(m).family == "cost-volume" and "cost_volume" in METHODS.get(m).needs}
    assert cost and not (ran & cost) and not {m for m in ran if m.startswith("psmnet-")}


def _fmt3(x: float) -> str:
    """Three significant digits (the tables' rule, written here from the README's examples)."""
    if x == 0:
        return "0"
    dec = max(2 - int(math.floor(math.log10(abs(x)))), 0)
    return f"{x:.{dec}f}"


def test_table_intervals_are_the_bootstrap_bounds(default_run):
    _, out = default_run
    sm = pd.read_csv(out / "summary.csv").set_index(["input", "method"])
    iv = pd.read_csv(out / "tables" / "table2_intervals.csv").set_index(["input", "method"])
    t2 = pd.read_csv(out / "tables" / "table2.csv")
    assert len(iv) == len(sm[sm.auc.notna()])
    for (inp, m), r in iv.iterrows():
        assert r.est == pytest.approx(sm.loc[(inp, m), "auc"], rel=1e-9)   # interval around the table's value
        assert r.lo <= r.est <= r.hi and r.n_boot == 200 and r.n_frames == 4   # the default run's resamples
    md = (out / "tables" / "table2.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| sample | sgbm"))
    ddcv = iv.loc[("sgbm", "ddcv")]
    cell = f"{_fmt3(ddcv.est)} ± "
    assert cell in row, (cell, row)
    half = float(row.split(cell)[1].split()[0])
    assert half == pytest.approx((ddcv.hi - ddcv.lo) / 2, abs=0.051 * 10 ** math.floor(math.log10(half)))
    assert "ddcv" in t2.columns


def test_report_numbers_equal_summary_and_per_frame(default_run):
    """Every number the page prints (Table II, rankings, per-frame AUCs, intervals, Table III)
    equals summary.csv / per_frame.csv / statistics.json at its printed decimals."""
    from helpers.report_dom import check_numbers

    _, out = default_run
    assert main(["report", str(out)]) == 0
    counts = check_numbers((out / "report.html").read_text(), out)
    assert counts["summary"] >= 2 * 12 and counts["per_frame"] >= 8 * 12 and counts["ci"] >= 12


def test_summarize_rebuilds_the_csvs_from_the_task_files(default_run, tmp_path):
    _, out = default_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    for f in ("per_frame.csv", "summary.csv", "curves.npz"):
        (copy / f).unlink()
    assert main(["summarize", str(copy)]) == 0
    for f in ("per_frame.csv", "summary.csv"):
        a, b = pd.read_csv(out / f), pd.read_csv(copy / f)
        pd.testing.assert_frame_equal(a.drop(columns=[c for c in TIMING if c in a]),
                                      b.drop(columns=[c for c in TIMING if c in b]), check_exact=True)
    ca, cb_ = np.load(out / "curves.npz"), np.load(copy / "curves.npz")
    assert sorted(ca.files) == sorted(cb_.files) and len(ca.files) > 20
    for k in ca.files:
        np.testing.assert_array_equal(ca[k], cb_[k], err_msg=k)
