"""Runner and results folder: end to end on generated data, resume after a kill, determinism,
executors, tables and plots from a saved folder."""
import json
import shutil

import numpy as np
import pandas as pd
import pytest

import confbench.results as results
import confbench.run as runner
from confbench.config import DatasetSpec, MethodSpec, RunConfig
from confbench.methods import register_method

from synth import make_folder_dataset

from confbench.results.compare import TIMING_COLUMNS as TIMING  # noqa: E402


def _random_conf(inputs, seed: int = 0):
    """Uniform random confidence (a method that knows nothing)."""
    import zlib

    rng = np.random.default_rng(zlib.crc32(inputs.frame_id.encode()) + seed)  # same in every interpreter
    return rng.random(inputs.shape).astype(np.float32)


@pytest.fixture(scope="module", autouse=True)
def _test_methods():
    """This module's two test methods, registered for its tests and removed afterwards."""
    from confbench.methods.base import METHODS

    register_method("_test_random", family="other", needs={"disparity"})(_random_conf)
    register_method("_test_fails_on_f001", family="other", needs={"disparity"})(_fails_on_f001)
    yield
    for name in ("_test_random", "_test_fails_on_f001"):
        METHODS._items.pop(name, None)
        METHODS._meta.pop(name, None)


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
    meta, pf, sm, curves = results.read_results(out)
    assert meta["status"] == "complete" and meta["reldepth_simulated"] is True
    assert meta["protocol"]["name"] == "default" and "exact" in meta["protocol_text"]
    for key in ("machine", "git", "methods", "config"):
        assert key in meta, key
    assert meta["machine"]["versions"]["numpy"] == np.__version__  # versions live under machine, nowhere else
    assert "versions" not in meta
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
    # pooled AUC recomputed independently (plain numpy, tests/refimpl.py) from the saved pixels
    from refimpl import exact_ties_curve, exact_ties_curve_from_tables, trapezoid_auc

    parts = list(results.iter_parts(out, "synth", "sgbm", "ddcv"))
    assert len(parts) == 3
    # DDCV's few distinct values are stored as tie tables (values, pixel counts, error sums)
    assert all(p.table is not None and p.conf is None for p in parts)
    assert sum(int(p.table.counts.sum()) for p in parts) == s.loc["ddcv", "n_pixels"]
    auc = 100 * trapezoid_auc(exact_ties_curve_from_tables([p.table for p in parts]))
    assert np.isclose(auc, s.loc["ddcv", "auc"], rtol=1e-9)
    # the random confidence keeps its pixels; recomputed from them
    parts = list(results.iter_parts(out, "synth", "sgbm", "_test_random"))
    assert all(p.table is None and p.conf is not None for p in parts)
    e = np.concatenate([p.err for p in parts]).astype(np.float64)
    c = np.concatenate([p.conf for p in parts]).astype(np.float64)
    assert np.isclose(100 * trapezoid_auc(exact_ties_curve(e, c)), s.loc["_test_random", "auc"], rtol=1e-9)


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
    assert len(list((out / "tasks").rglob("frame.json"))) == 2
    assert json.loads((out / "run.json").read_text())["status"] == "running"
    # half-written temp files from the kill (a task result, an input cache entry) must not matter,
    # and the next run removes them
    (out / "tasks" / ".junk.json.x1.tmp").write_text("{")
    (out / "cache" / "inputs").mkdir(parents=True, exist_ok=True)
    (out / "cache" / "inputs" / ".f001.pfm.x2.tmp").write_bytes(b"Pf")
    calls = []
    real = runner.run_task

    def counting(task):
        calls.append(task.key)
        return real(task)

    import confbench.run.execute as execute

    try:
        execute.run_task = counting
        runner.run(cfg, out, progress=False, log=None)
    finally:
        execute.run_task = real
    assert len(calls) == 1  # only the unfinished task was recomputed
    assert list(out.rglob("*.tmp")) == []
    a = pd.read_csv(ref / "per_frame.csv")
    b = pd.read_csv(out / "per_frame.csv")
    pd.testing.assert_frame_equal(strip_timing(a), strip_timing(b))
    pd.testing.assert_frame_equal(strip_timing(pd.read_csv(ref / "summary.csv")),
                                  strip_timing(pd.read_csv(out / "summary.csv")))


def test_rerun_is_deterministic_and_a_smaller_config_reports_only_its_methods(dataset, tmp_path):
    cfg = make_cfg(dataset, methods=("da", "mdd"))
    a = runner.run(cfg, tmp_path / "a", progress=False, log=None)
    b = runner.run(cfg, tmp_path / "b", progress=False, log=None)
    pa, pb = pd.read_csv(a / "per_frame.csv"), pd.read_csv(b / "per_frame.csv")
    pd.testing.assert_frame_equal(strip_timing(pa), strip_timing(pb))
    # the same folder with fewer methods: stored results are reused, the tables show only the plan
    runner.run(make_cfg(dataset, methods=("da",)), a, progress=False, log=None)
    _, pf, sm, _ = results.read_results(a)
    assert set(pf.method) == {"da", "optimal"} and set(sm.method) == {"da", "optimal"}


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
    meta, pf, sm, _ = results.read_results(out)
    assert meta["protocol"]["name"] == preset
    s = sm.set_index("method")
    if preset == "poggi":  # fraction, mean of per-image AUCs
        assert 0 <= s.loc["da", "auc"] <= 1
        ok = pf[(pf.method == "da") & (pf.status == "ok")]
        assert np.isclose(s.loc["da", "auc"], ok.auc.mean())
    else:
        assert "auc_d1" in sm.columns and np.isfinite(s.loc["da", "auc_d1"])


def test_empty_frame_is_skipped_and_counted(tmp_path):
    root = make_folder_dataset(tmp_path / "ds", n=2)
    from confbench.io.pfm import write_pfm

    write_pfm(root / "gt" / "f001.pfm", np.full((72, 104), np.inf, np.float32))
    out = runner.run(make_cfg(root, methods=("da",)), tmp_path / "run", progress=False, log=None)
    _, pf, sm, _ = results.read_results(out)
    empty = pf[pf.frame == "f001"]
    assert set(empty.status) == {"empty"} and empty.reason.str.contains("empty").all()
    s = sm.set_index("method")
    assert s.loc["da", "n_frames"] == 1 and s.loc["da", "n_skipped"] == 1 and np.isfinite(s.loc["da", "auc"])


def test_tables_and_plots_from_saved_folder(dataset, tmp_path):
    from confbench.report.plots import write_plots
    from confbench.report.tables import write_tables

    out = runner.run(make_cfg(dataset), tmp_path / "run", progress=False, log=None)
    shutil.rmtree(out / "cache")  # tables/plots need only the saved results
    paths, _ = write_tables(out, compare_paper=True)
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
    meta, pf, sm, _ = results.read_results(out)
    assert len(meta["missing_inputs"]) == 1
    f2 = pf[pf.frame == "f002"]
    assert set(f2.status) == {"skipped"} and f2.reason.str.contains("f002").all()
    assert sm.set_index("method").loc["da", "n_frames"] == 2
    # a +0.5 px offset everywhere: EPE 0.5 and a constant error, so every ranking is optimal:
    # curve 0 at density 0, then 0.5 -> trapezoid AUC = 0.5 * (1 - 1/40) = 0.4875, x100
    s = sm.set_index("method")
    assert np.isclose(s.loc["da", "input_epe"], 0.5, atol=1e-5)
    assert np.isclose(s.loc["da", "auc"], 48.75, atol=1e-3) and np.isclose(s.loc["optimal", "auc"], 48.75, atol=1e-3)


def _counting(monkeypatch):
    """Patch the task function to record which (frame, methods) each rerun computes."""
    import confbench.run.execute as execute

    calls = []
    real = execute.run_task

    def counting(task):
        calls.append((task.frame.frame_id, tuple(task.todo)))
        return real(task)

    monkeypatch.setattr(execute, "run_task", counting)
    return calls


def _preds(dataset, folder, offset=0.5, frames=("f000", "f001", "f002")):
    from confbench.io.pfm import read_pfm, write_pfm

    folder.mkdir(exist_ok=True)
    for fid in frames:
        write_pfm(folder / f"{fid}.pfm", read_pfm(dataset / "gt" / f"{fid}.pfm") + offset)
    return folder


def test_replacing_a_prediction_recomputes_exactly_that_task(dataset, tmp_path, monkeypatch):
    """#13.1: keys follow the data read; main used the config text and kept the stale EPE."""
    from confbench.io.pfm import read_pfm, write_pfm

    preds = _preds(dataset, tmp_path / "preds")
    cfg = make_cfg(dataset, methods=("da", "mdd"), inputs=())
    cfg.inputs = [{"name": "mine", "type": "files", "root": str(preds)}]
    out = runner.run(cfg, tmp_path / "run", progress=False, log=None)
    before = results.read_results(out)[1].set_index(["frame", "method"])
    assert np.allclose(before.xs("optimal", level="method").input_epe, 0.5, atol=1e-5)
    gt = read_pfm(dataset / "gt" / "f001.pfm")
    write_pfm(preds / "f001.pfm", gt + 2.0)  # a different prediction for one frame
    calls = _counting(monkeypatch)
    logs = []
    runner.run(cfg, out, progress=False, log=logs.append)
    assert calls == [("f001", ("da", "mdd"))]
    assert any("prediction file changed" in line for line in logs), logs
    after = results.read_results(out)[1].set_index(["frame", "method"])
    assert np.isclose(after.loc[("f001", "optimal"), "input_epe"], 2.0, atol=1e-5)
    assert np.isclose(after.loc[("f000", "optimal"), "input_epe"], 0.5, atol=1e-5)
    # a fresh folder gives the same numbers as the resumed one
    fresh = results.read_results(runner.run(cfg, tmp_path / "fresh", progress=False, log=None))[1]
    pd.testing.assert_frame_equal(strip_timing(fresh).reset_index(drop=True),
                                  strip_timing(results.read_results(out)[1]).reset_index(drop=True))
    # touching a file (same bytes, new mtime) keeps its results
    import os

    os.utime(preds / "f002.pfm")
    calls.clear()
    runner.run(cfg, out, progress=False, log=None)
    assert calls == []


def test_adding_a_method_computes_only_that_method(dataset, tmp_path, monkeypatch):
    cfg = make_cfg(dataset, methods=("da",))
    out = runner.run(cfg, tmp_path / "run", progress=False, log=None)
    first = results.read_results(out)[1]
    calls = _counting(monkeypatch)
    logs = []
    runner.run(make_cfg(dataset, methods=("da", "mdd")), out, progress=False, log=logs.append)
    assert sorted(calls) == [("f000", ("mdd",)), ("f001", ("mdd",)), ("f002", ("mdd",))]
    assert any("3 method added" in line for line in logs), logs
    pf = results.read_results(out)[1]
    da = lambda df: strip_timing(df[df.method == "da"]).reset_index(drop=True)  # noqa: E731
    pd.testing.assert_frame_equal(da(first), da(pf))
    # changing a parameter recomputes that method only, and says why
    calls.clear()
    logs.clear()
    cfg2 = make_cfg(dataset, methods=("da", "mdd"))
    cfg2.methods[1].params = {"radius": 2}
    runner.run(cfg2, out, progress=False, log=logs.append)
    assert sorted(calls) == [("f000", ("mdd",)), ("f001", ("mdd",)), ("f002", ("mdd",))]
    assert any("method parameters or weights changed" in line for line in logs), logs


def test_run_json_records_every_resolved_parameter(dataset, tmp_path):
    """#18: run.json holds each method's full record (defaults included), not just overrides."""
    from confbench.methods import get_method

    cfg = make_cfg(dataset, methods=("da", "ddcv"))
    cfg.methods[1].params = {"sigma": 3.0}
    meta = results.read_results(runner.run(cfg, tmp_path / "run", progress=False, log=None))[0]
    rec = meta["methods"]["ddcv"]
    assert rec["params"] == {**get_method("ddcv").params, "sigma": 3.0} and rec["overrides"] == {"sigma": 3.0}
    assert len(rec["params"]) > 5 and rec["module"] == "confbench.methods.ddcv"
    assert rec["distribution"].startswith("confbench ")
    assert meta["methods"]["da"]["params"] == get_method("da").params


def test_bad_parameters_fail_before_any_work(dataset, tmp_path):
    """#13.6: a typo'd or mistyped parameter is a ConfigError at planning, not a dropped column."""
    from confbench.errors import ConfigError

    cfg = make_cfg(dataset, methods=("da",))
    cfg.methods[0].params = {"radiuss": 3}
    with pytest.raises(ConfigError, match=r"no parameter 'radiuss' \(did you mean 'radius'\?\)"):
        runner.run(cfg, tmp_path / "a", progress=False, log=None)
    cfg.methods[0].params = {"radius": "3x"}
    with pytest.raises(ConfigError, match="parameter radius expects int"):
        runner.run(cfg, tmp_path / "b", progress=False, log=None)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def _fails_on_f001(inputs):
    """A method (a plugin, say) that raises a plain Python error on one frame."""
    if inputs.frame_id == "f001":
        raise ValueError("boom on f001")
    return np.ones(inputs.shape, np.float32)


def test_a_method_failing_on_a_frame_is_recorded_and_retried(dataset, tmp_path, monkeypatch):
    from confbench.errors import RunFailedError

    cfg = make_cfg(dataset, methods=("da", "_test_fails_on_f001"))
    with pytest.raises(RunFailedError, match=r"1 method result\(s\) failed.*f001") as exc:   # cb.run raises
        runner.run(cfg, tmp_path / "run", progress=False, log=None)
    out = exc.value.out
    assert runner.run(cfg, tmp_path / "run", progress=False, log=None, check=False) == out
    meta, pf, _, _ = results.read_results(out)
    bad = pf[(pf.method == "_test_fails_on_f001") & (pf.frame == "f001")]
    assert list(bad.status) == ["failed"] and "ValueError: boom on f001" in bad.reason.iloc[0]
    assert len(meta["failures"]) == 1 and "f001" in meta["failures"][0]
    calls = _counting(monkeypatch)
    runner.run(cfg, out, progress=False, log=None, check=False)
    assert calls == [("f001", ("_test_fails_on_f001",))]  # a failure is not a result: retried


def _local_method_plan(dataset):
    from confbench.methods.base import METHODS, register_method

    def local_conf(inputs):  # defined inside a function: process workers cannot import it
        return np.ones(inputs.shape, np.float32)

    register_method("_test_local", family="other")(local_conf)
    return METHODS


def test_a_method_workers_cannot_import_is_refused_up_front(dataset, tmp_path):
    """#13.8: main ran it in process workers where it was 'unknown' and exited 0."""
    from confbench.errors import ConfigError
    from confbench.executors import ProcessExecutor

    _local_method_plan(dataset)
    with pytest.raises(ConfigError, match="method '_test_local'.*cannot be sent to processes workers"):
        runner.run(make_cfg(dataset, methods=("_test_local",)), tmp_path / "p", executor=ProcessExecutor(2),
                   progress=False, log=None)
    # serially it runs
    runner.run(make_cfg(dataset, methods=("_test_local",)), tmp_path / "s", progress=False, log=None)


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_results_files_honour_the_umask_and_name_no_absolute_path(dataset, tmp_path, umask, mode):
    """Several umasks: a hard-coded 0644 (or 0600) passes at most one of them."""
    import os
    import stat

    old = os.umask(umask)
    try:
        out = runner.run(make_cfg(dataset, methods=("da",)), tmp_path / "run", progress=False, log=None)
    finally:
        os.umask(old)
    files = [p for p in out.rglob("*") if p.is_file()]
    assert {"run.json", "per_frame.csv", "summary.csv", "frame.json", "curves.npz"} <= {p.name for p in files}
    for f in files:
        assert stat.S_IMODE(f.stat().st_mode) == mode, (f, oct(stat.S_IMODE(f.stat().st_mode)))
    text = (out / "run.json").read_text()
    assert str(tmp_path) not in text and str(dataset) not in text


def test_process_executor_runs_builtin_onnx_methods(dataset, tmp_path):
    """Built-in methods travel to workers by name (ccnn's runner is a closure): not refused, and
    the same numbers as a serial run."""
    from confbench.executors import ProcessExecutor

    cfg = make_cfg(dataset, methods=("ccnn", "_test_random"))
    a = runner.run(cfg, tmp_path / "serial", progress=False, log=None)
    b = runner.run(cfg, tmp_path / "procs", executor=ProcessExecutor(2), progress=False, log=None)
    pa, pb = pd.read_csv(a / "per_frame.csv"), pd.read_csv(b / "per_frame.csv")
    assert set(pa[pa.method == "ccnn"].status) == {"ok"}
    pd.testing.assert_frame_equal(strip_timing(pa), strip_timing(pb))


def test_builtin_closure_methods_pickle_whatever_the_import_order():
    """Regression: with confbench.methods.onnx_models imported before the registry loaded its
    built-ins, ccnn was sent by record (a closure) and the process executor refused it."""
    import subprocess
    import sys

    code = ("import pickle, confbench.methods.onnx_models\n"
            "from confbench.methods import get_method\n"
            "print(pickle.loads(pickle.dumps(get_method('ccnn'))).name)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "ccnn", r.stderr
