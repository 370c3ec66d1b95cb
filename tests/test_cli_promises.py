"""README promises without a test before issue #22, through the CLI and the results folder's files:
`prior-sweep`, the † mark of Table II, executors (`--workers`, `--executor`) equal to serial on every
file including curves.npz, config bindings (`input =`, `all_inputs`) of methods and precomputed maps,
and the adcensus / psmnet inputs through the runner.
"""
import json
import platform

import numpy as np
import pandas as pd
import pytest

from confbench.cli import main
from confbench.io.pfm import read_pfm, write_pfm

from synth import make_folder_dataset

from confbench.results.compare import TIMING_COLUMNS as TIMING  # noqa: E402
Q = ["--no-plots", "--quiet"]


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("promises"), n=2)


def _no_timing(df):
    return df.drop(columns=[c for c in TIMING if c in df.columns])


def _cli(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    assert rc == 0, cap.err[-3000:]
    return cap.out, cap.err


# ------------------------------------------------------------------ prior-sweep

def test_prior_sweep_runs_each_strength_as_a_simulated_prior(ds, tmp_path, capsys):
    out = tmp_path / "sweep"
    stdout, _ = _cli(["prior-sweep", "--dataset", "folder", "--root", str(ds), "--inputs", "sgbm",
                      "--strengths", "0,1,4", "--out", str(out), "--quiet"], capsys)
    assert "relative depth simulated from ground truth" in stdout
    for f in ("prior_sweep.csv", "prior_sweep.md", "prior_sweep.png"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    assert "relative depth simulated from ground truth" in (out / "prior_sweep.md").read_text()
    tab = pd.read_csv(out / "prior_sweep.csv").set_index("method")
    cols = [c for c in tab.columns if c not in ("dataset", "input")]
    assert [float(c) for c in cols] == [0.0, 1.0, 4.0]
    assert {"ddcv", "ddcv-ref", "optimal"} <= set(tab.index)
    for m in set(tab.index) - {"ddcv", "ddcv-ref"}:      # prior-free rows do not move
        assert tab.loc[m, cols].nunique() == 1, m
    assert tab.loc["ddcv", cols].nunique() > 1           # the prior does
    # each strength is exactly a run with `--reldepth simulated:S`
    one = tmp_path / "one"
    _cli(["run", "--dataset", "folder", "--root", str(ds), "--inputs", "sgbm", "--methods", "ddcv",
          "--reldepth", "simulated:4", "--out", str(one)] + Q, capsys)
    s = pd.read_csv(one / "summary.csv").set_index("method")
    assert tab.loc["ddcv", "4.0"] == pytest.approx(s.loc["ddcv", "auc"], rel=1e-9)
    assert json.loads((one / "run.json").read_text())["reldepth_simulated"] is True


# ------------------------------------------------------------------ † marks

@pytest.fixture(scope="module")
def ds8(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("dagger"), n=8, shape=(48, 72))


def _table2_row(out):
    md = (out / "tables" / "table2.md").read_text()
    return md, next(line for line in md.splitlines() if line.startswith("| folder | sgbm"))


def test_dagger_marks_a_best_entry_not_significantly_better(ds8, tmp_path, capsys):
    """Two identical methods: the best is not significantly better than the runner-up -> † and a
    footer line saying why; a clearly better method on 8 frames -> bold, no †."""
    cfg = tmp_path / "tie.toml"
    cfg.write_text(f'methods = ["da", {{name = "da", label = "da-again"}}]\nreldepth = "none"\n'
                   f'[[datasets]]\nname = "folder"\nroot = "{ds8}"\n')
    out = tmp_path / "tie"
    _cli(["run", "--config", str(cfg), "--out", str(out)] + Q, capsys)
    md, row = _table2_row(out)
    assert row.count("†") == 1 and "**" in row
    assert "is not significantly better than" in md
    # clearly different: DDCV with a near-perfect prior against DB (the worst hand-crafted measure)
    out2 = tmp_path / "clear"
    _cli(["run", "--dataset", "folder", "--root", str(ds8), "--inputs", "sgbm", "--methods", "ddcv,db",
          "--reldepth", "simulated:0", "--out", str(out2)] + Q, capsys)
    sm = pd.read_csv(out2 / "summary.csv").set_index("method")
    pf = pd.read_csv(out2 / "per_frame.csv")
    a = pf[pf.method == "ddcv"].set_index("frame").auc
    b = pf[pf.method == "db"].set_index("frame").auc
    assert (a < b).all() and len(a) == 8 and sm.loc["ddcv", "auc"] < sm.loc["db", "auc"]
    md2, row2 = _table2_row(out2)
    assert "†" not in row2 and "**" in row2
    assert "is not significantly better" not in md2


# ------------------------------------------------------------------ executors

def _all_equal(a, b):
    pd.testing.assert_frame_equal(_no_timing(pd.read_csv(a / "per_frame.csv")),
                                  _no_timing(pd.read_csv(b / "per_frame.csv")), check_exact=True)
    pd.testing.assert_frame_equal(_no_timing(pd.read_csv(a / "summary.csv")),
                                  _no_timing(pd.read_csv(b / "summary.csv")), check_exact=True)
    ca, cb = np.load(a / "curves.npz"), np.load(b / "curves.npz")
    assert sorted(ca.files) == sorted(cb.files) and len(ca.files) >= 5
    for k in ca.files:
        np.testing.assert_array_equal(ca[k], cb[k], err_msg=k)


def _exec_base(ds):
    return ["run", "--dataset", "folder", "--root", str(ds), "--inputs", "sgbm,bm", "--methods", "da,ddcv,ccnn",
            "--reldepth", "simulated"] + Q


@pytest.fixture(scope="module")
def serial_run(ds, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "serial"
    assert main(_exec_base(ds) + ["--out", str(out)]) == 0
    ex = json.loads((out / "run.json").read_text())["executor"]
    assert ex["type"] == "serial" and ex["allocator"]["policy"] == _REUSE, ex
    return out


_REUSE = "reuse" if platform.libc_ver()[0] == "glibc" else "system"


@pytest.mark.parametrize("flags, kind", [(["--workers", "2"], "processes"),
                                         (["--executor", "processes", "--workers", "2"], "processes"),
                                         (["--executor", "dask", "--workers", "2"], "dask"),
                                         (["--allocator", "system"], "serial")])
def test_executors_equal_serial_on_every_file(ds, serial_run, tmp_path, capsys, flags, kind):
    _cli(_exec_base(ds) + flags + ["--out", str(tmp_path / kind)], capsys)
    _all_equal(serial_run, tmp_path / kind)
    ex = json.loads((tmp_path / kind / "run.json").read_text())["executor"]
    assert ex["type"] == kind and ex.get("workers", 2) == 2, ex   # the CLI wiring: what was asked for ran
    if "--allocator" in flags and _REUSE == "reuse":  # this process runs "reuse" since serial_run: says so
        assert ex["allocator"]["requested"] == "system" and ex["allocator"]["policy"] == "reuse", ex
        assert "earlier in this process" in ex["allocator"]["note"]
    else:
        assert ex["allocator"]["policy"] == _REUSE, ex


# ------------------------------------------------------------------ bindings

def _preds(ds, folder, seed):
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    for i in range(2):
        g = read_pfm(ds / "gt" / f"f{i:03d}.pfm")
        d = np.clip(np.where(np.isfinite(g), g, 5.0) + rng.normal(0, 0.6, g.shape), 0.5, None).astype(np.float32)
        write_pfm(folder / f"f{i:03d}.pfm", d)
    return folder


def _conf(folder):
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(4)
    for i in range(2):
        np.save(folder / f"f{i:03d}.npy", rng.random((72, 104)).astype(np.float32))
    return folder


def test_config_bindings_input_and_all_inputs(ds, tmp_path, capsys):
    a, b, conf = _preds(ds, tmp_path / "a", 1), _preds(ds, tmp_path / "b", 2), _conf(tmp_path / "conf")
    head = (f'reldepth = "none"\n[[datasets]]\nname = "folder"\nroot = "{ds}"\ninputs = ["netA", "netB"]\n'
            f'[[inputs]]\nname = "netA"\ntype = "files"\nroot = "{a}"\n'
            f'[[inputs]]\nname = "netB"\ntype = "files"\nroot = "{b}"\n')
    cases = {
        # a precomputed map bound to one input by `input =`
        "bound": ('methods = ["da", {name = "precomputed", params = {root = "%s"}, input = "netB"}]\n' % conf,
                  {"precomputed": {"netB"}, "da": {"netA", "netB"}}),
        # everywhere, said so
        "all": ('methods = ["da", {name = "precomputed", params = {root = "%s"}, all_inputs = true}]\n' % conf,
                {"precomputed": {"netA", "netB"}, "da": {"netA", "netB"}}),
        # an ordinary method restricted to one input
        "method": ('methods = [{name = "da", input = "netA"}, "mdd"]\n', {"da": {"netA"}, "mdd": {"netA", "netB"}}),
    }
    for name, (methods, expect) in cases.items():
        cfg = tmp_path / f"{name}.toml"
        cfg.write_text(methods + head)
        out = tmp_path / name
        _cli(["run", "--config", str(cfg), "--out", str(out)] + Q, capsys)
        pf = pd.read_csv(out / "per_frame.csv")
        got = {m: set(pf[pf.method == m].input) for m in expect}
        assert got == expect, (name, got)
        meta = json.loads((out / "run.json").read_text())
        if name == "bound":
            assert meta["methods"]["precomputed"]["bound_input"] == "netB"
        if name == "all":
            spec = next(m for m in meta["config"]["methods"] if m["name"] == "precomputed")
            assert spec["all_inputs"] is True and meta["methods"]["precomputed"]["bound_input"] is None
    # an unknown input name in `input =` is refused before any work
    cfg = tmp_path / "bad.toml"
    cfg.write_text('methods = [{name = "da", input = "netC"}]\n' + head)
    assert main(["run", "--config", str(cfg), "--out", str(tmp_path / "bad")] + Q) == 1
    assert "netC" in capsys.readouterr().err and not (tmp_path / "bad" / "summary.csv").exists()


# ------------------------------------------------------------------ adcensus and psmnet through the runner

def test_adcensus_input_feeds_the_cost_volume_methods(ds, tmp_path, capsys):
    out = tmp_path / "adc"
    _cli(["run", "--dataset", "folder", "--root", str(ds), "--inputs", "adcensus,adcensus-sgm",
          "--methods", "msm,pkr,lrd,samm,apkr,da", "--reldepth", "none", "--out", str(out)] + Q, capsys)
    pf = pd.read_csv(out / "per_frame.csv")
    assert set(pf.input) == {"adcensus", "adcensus-sgm"}
    for m in ("msm", "pkr", "lrd", "samm", "apkr", "da"):
        rows = pf[pf.method == m]
        assert len(rows) == 4 and set(rows.status) == {"ok"} and rows.auc.notna().all(), m
    sm = pd.read_csv(out / "summary.csv").set_index(["input", "method"])
    # the measures are informative on these scenes: better than the input's mean error x 100
    assert (sm.xs("msm", level="method").auc < 100 * sm.xs("msm", level="method").input_epe).all()


def test_psmnet_input_and_its_softmax_methods(tmp_path, capsys):
    # PSMNet's KITTI weights on a tiny synthetic scene are off in scale (~1.6x), which the scale
    # check rightly refuses: accepted here with the documented override (the test is the wiring)
    small = make_folder_dataset(tmp_path / "ds", n=1, shape=(64, 96))
    out = tmp_path / "psm"
    _cli(["run", "--dataset", "folder", "--root", str(small), "--inputs", "psmnet", "--no-sanity-check",
          "--methods", "psmnet-peak,psmnet-entropy,da", "--reldepth", "none", "--out", str(out)] + Q, capsys)
    pf = pd.read_csv(out / "per_frame.csv")
    assert set(pf.input) == {"psmnet"}
    for m in ("psmnet-peak", "psmnet-entropy", "da"):
        r = pf[pf.method == m]
        assert len(r) == 1 and r.status.iloc[0] == "ok" and np.isfinite(r.auc.iloc[0]), m
    meta = json.loads((out / "run.json").read_text())
    assert "psmnet" in json.dumps(meta["inputs"])


def test_the_allocator_policies_give_identical_results_in_fresh_processes(ds, tmp_path):
    """README: "Results are identical either way": each policy in a fresh `confbench run` process (so
    `system` is really the C allocator's defaults there), every file compared exactly."""
    import subprocess
    import sys

    outs = {}
    for policy in ("system", "reuse"):
        outs[policy] = tmp_path / policy
        r = subprocess.run([sys.executable, "-m", "confbench", *_exec_base(ds), "--allocator", policy,
                            "--out", str(outs[policy])], capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        ex = json.loads((outs[policy] / "run.json").read_text())["executor"]["allocator"]
        assert ex["policy"] == (policy if _REUSE == "reuse" else "system") and "requested" not in ex, ex
    _all_equal(outs["system"], outs["reuse"])
