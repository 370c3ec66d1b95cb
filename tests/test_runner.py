"""Runner and results folder: end to end on generated data, resume after a kill, determinism,
executors, tables and plots from a saved folder."""
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from confbench import runner
from confbench.config import DatasetSpec, MethodSpec, RunConfig
from confbench.methods import register_method

from synth import make_folder_dataset

TIMING = ["time_ms", "ms_per_mp"]


@register_method("_test_random", family="other", needs={"disparity"})
def _random_conf(inputs, seed: int = 0):
    """Uniform random confidence (a method that knows nothing)."""
    rng = np.random.default_rng(abs(hash(inputs.frame_id)) % (2**32) + seed)
    return rng.random(inputs.shape).astype(np.float32)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("synth"), n=3)


def make_cfg(root, methods=("da", "ddcv", "_test_random"), protocol="default", inputs=("sgbm",)):
    return RunConfig(datasets=[DatasetSpec(name="folder", root=str(root), label="synth")],
                     inputs=[{"name": i} for i in inputs], methods=[MethodSpec(m) for m in methods],
                     reldepth={"type": "simulated", "strength": 0.3, "seed": 0}, protocol=protocol,
                     warmup=0, repeats=1)


def strip_timing(df):
    return df.drop(columns=[c for c in TIMING if c in df.columns])


def test_end_to_end_folder(dataset, tmp_path):
    out = runner.run(make_cfg(dataset), tmp_path / "run", progress=False, log=None)
    meta, pf, sm, curves = runner.read_results(out)
    assert meta["status"] == "complete" and meta["reldepth_simulated"] is True
    assert meta["protocol"]["name"] == "default" and "exact" in meta["protocol_text"]
    for key in ("machine", "versions", "git", "methods", "config"):
        assert key in meta or key in meta["machine"]
    # 3 frames x (3 methods + optimal)
    assert len(pf) == 3 * 4 and set(pf.status) == {"ok"}
    assert set(sm.method) == {"da", "ddcv", "_test_random", "optimal"}
    s = sm.set_index("method")
    # DDCV with a decent prior beats a random confidence; nothing beats optimal
    assert s.loc["ddcv", "auc"] < s.loc["_test_random", "auc"]
    assert all(s.loc[m, "auc"] >= s.loc["optimal", "auc"] - 1e-9 for m in ("da", "ddcv", "_test_random"))
    # a random confidence's curve is flat-ish: its AUC is close to the input EPE x 100
    assert abs(s.loc["_test_random", "auc"] / (100 * s.loc["_test_random", "input_epe"]) - 1) < 0.15
    assert curves["__densities__"].shape == (21,)
    assert curves["synth|sgbm|ddcv"].shape == (21,)
    # pooled AUC recomputed independently from the saved pixels
    from confbench.metrics.roc import auc, density_grid, roc_curve

    errs, confs = [], []
    for f in sorted((out / "tasks").rglob("*.npz")):
        with np.load(f) as z:
            errs.append(z["err"]), confs.append(z["conf/ddcv"])
    e, c = np.concatenate(errs).astype(np.float64), np.concatenate(confs).astype(np.float64)
    d = density_grid(20)
    assert np.isclose(100 * auc(roc_curve(e, c, d, ties="exact"), d), s.loc["ddcv", "auc"], rtol=1e-9)


def test_resume_after_kill_loses_nothing(dataset, tmp_path):
    cfg = make_cfg(dataset)
    ref = runner.run(cfg, tmp_path / "ref", progress=False, log=None)

    class Killed(Exception):
        pass

    class DyingExecutor:
        """Runs two tasks, then dies like a killed process (no cleanup)."""

        def describe(self):
            return {"type": "serial"}

        def map_unordered(self, fn, tasks):
            for i, t in enumerate(tasks):
                if i == 2:
                    raise Killed()
                yield t, fn(t)

    out = tmp_path / "killed"
    with pytest.raises(Killed):
        runner.run(cfg, out, executor=DyingExecutor(), progress=False, log=None)
    assert len(list((out / "tasks").rglob("*.json"))) == 2
    assert json.loads((out / "run.json").read_text())["status"] == "running"
    # a half-written temp file from the kill must not matter
    (out / "tasks" / "junk.json.tmp").write_text("{")
    calls = []
    real = runner.run_task

    def counting(task):
        calls.append(task.key)
        return real(task)

    runner_run_task = runner.run_task
    try:
        runner.run_task = counting
        runner.run(cfg, out, progress=False, log=None)
    finally:
        runner.run_task = runner_run_task
    assert len(calls) == 1  # only the unfinished task was recomputed
    a = pd.read_csv(ref / "per_frame.csv")
    b = pd.read_csv(out / "per_frame.csv")
    pd.testing.assert_frame_equal(strip_timing(a), strip_timing(b))
    pd.testing.assert_frame_equal(strip_timing(pd.read_csv(ref / "summary.csv")),
                                  strip_timing(pd.read_csv(out / "summary.csv")))


def test_rerun_is_deterministic_and_config_change_is_refused(dataset, tmp_path):
    cfg = make_cfg(dataset, methods=("da", "mdd"))
    a = runner.run(cfg, tmp_path / "a", progress=False, log=None)
    b = runner.run(cfg, tmp_path / "b", progress=False, log=None)
    pa, pb = pd.read_csv(a / "per_frame.csv"), pd.read_csv(b / "per_frame.csv")
    pd.testing.assert_frame_equal(strip_timing(pa), strip_timing(pb))
    from confbench.errors import ConfigError

    with pytest.raises(ConfigError, match="different configuration"):
        runner.run(make_cfg(dataset, methods=("da",)), a, progress=False, log=None)


def test_process_executor_matches_serial(dataset, tmp_path):
    from confbench.executors import ProcessExecutor

    cfg = make_cfg(dataset, methods=("da", "dtd"), inputs=("sgbm", "bm"))
    a = runner.run(cfg, tmp_path / "serial", progress=False, log=None)
    b = runner.run(cfg, tmp_path / "procs", executor=ProcessExecutor(2), progress=False, log=None)
    pa, pb = pd.read_csv(a / "per_frame.csv"), pd.read_csv(b / "per_frame.csv")
    pd.testing.assert_frame_equal(strip_timing(pa), strip_timing(pb))
    assert (a / "summary.csv").read_text().splitlines()[0] == (b / "summary.csv").read_text().splitlines()[0]
    sa, sb = pd.read_csv(a / "summary.csv"), pd.read_csv(b / "summary.csv")
    pd.testing.assert_frame_equal(strip_timing(sa), strip_timing(sb))


@pytest.mark.parametrize("preset", ["sednet", "poggi"])
def test_presets_run(dataset, tmp_path, preset):
    out = runner.run(make_cfg(dataset, methods=("da",), protocol=preset), tmp_path / preset, progress=False, log=None)
    meta, pf, sm, _ = runner.read_results(out)
    assert meta["protocol"]["name"] == preset
    s = sm.set_index("method")
    if preset == "poggi":  # fraction, mean of per-image AUCs
        assert 0 <= s.loc["da", "auc"] <= 1
        ok = pf[(pf.method == "da") & (pf.status == "ok")]
        assert np.isclose(s.loc["da", "auc"], ok.auc.mean())
    else:
        assert "d1_auc" in sm.columns and np.isfinite(s.loc["da", "d1_auc"])


def test_empty_frame_is_skipped_and_counted(tmp_path):
    root = make_folder_dataset(tmp_path / "ds", n=2)
    from confbench.io.pfm import write_pfm

    write_pfm(root / "gt" / "f001.pfm", np.full((72, 104), np.inf, np.float32))
    out = runner.run(make_cfg(root, methods=("da",)), tmp_path / "run", progress=False, log=None)
    _, pf, sm, _ = runner.read_results(out)
    empty = pf[pf.frame == "f001"]
    assert set(empty.status) == {"empty"} and empty.reason.str.contains("empty").all()
    s = sm.set_index("method")
    assert s.loc["da", "n_frames"] == 1 and s.loc["da", "n_skipped"] == 1 and np.isfinite(s.loc["da", "auc"])


def test_tables_and_plots_from_saved_folder(dataset, tmp_path):
    from confbench.report.plots import write_plots
    from confbench.report.tables import write_tables

    out = runner.run(make_cfg(dataset), tmp_path / "run", progress=False, log=None)
    shutil.rmtree(out / "cache")  # tables/plots need only the saved results
    paths = write_tables(out, compare_paper=True)
    t2 = (out / "tables" / "table2_compare.md").read_text()
    assert "| synth | sgbm |" in t2 and "PUBLISHED" in t2 and "SIMULATED" in t2.upper()
    csv = pd.read_csv(paths["table2.csv"])
    assert list(csv.columns[-4:]) == ["da", "ddcv", "_test_random", "optimal"] and len(csv) == 1
    row = [l for l in t2.splitlines() if l.startswith("| synth |")][0]
    assert row.count("**") == 2  # exactly one bold cell: the best method
    tex = (out / "tables" / "table2_compare.tex").read_text()
    assert r"\toprule" in tex and r"\textbf{" in tex
    t3 = pd.read_csv(paths["table3.csv"])
    assert set(t3.method) == {"da", "ddcv", "_test_random"} and (t3.ms_per_mp > 0).all()
    res = write_plots(out)
    assert all(p.exists() and p.stat().st_size > 1000 for p in res["roc"])
    assert {p.suffix for p in res["roc"]} == {".png", ".pdf"}
    assert res["curves_per_panel"] == {("synth", "sgbm"): 4}  # 3 methods + optimal
    assert len(res["confmaps"]) == 1


def test_missing_prediction_is_an_error_unless_skip_missing(dataset, tmp_path):
    from confbench.errors import InputError
    from confbench.io.pfm import write_pfm
    from confbench.io.pfm import read_pfm

    preds = tmp_path / "preds"
    preds.mkdir()
    for fid in ("f000", "f001"):  # f002 missing
        write_pfm(preds / f"{fid}.pfm", read_pfm(dataset / "gt" / f"{fid}.pfm") + 0.5)
    cfg = make_cfg(dataset, methods=("da",), inputs=())
    cfg.inputs = [{"name": "mine", "type": "files", "root": str(preds)}]
    with pytest.raises(InputError, match=r"1 prediction file\(s\) missing: input 'mine' has no file for synth/f002"):
        runner.run(cfg, tmp_path / "strict", progress=False, log=None)
    assert not (tmp_path / "strict" / "tasks").exists()  # refused before any work
    cfg.skip_missing = True
    out = runner.run(cfg, tmp_path / "lenient", progress=False, log=None)
    meta, pf, sm, _ = runner.read_results(out)
    assert len(meta["missing_inputs"]) == 1
    f2 = pf[pf.frame == "f002"]
    assert set(f2.status) == {"skipped"} and f2.reason.str.contains("f002").all()
    assert sm.set_index("method").loc["da", "n_frames"] == 2
    # a +0.5 px offset everywhere: EPE 0.5 and a constant error, so every ranking is optimal:
    # curve 0 at density 0, then 0.5 -> trapezoid AUC = 0.5 * (1 - 1/40) = 0.4875, x100
    s = sm.set_index("method")
    assert np.isclose(s.loc["da", "input_epe"], 0.5, atol=1e-5)
    assert np.isclose(s.loc["da", "auc"], 48.75, atol=1e-3) and np.isclose(s.loc["optimal", "auc"], 48.75, atol=1e-3)
