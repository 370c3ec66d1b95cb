"""The process pool re-runs the tasks of a worker that died on a fresh pool (bounded retries),
like the Dask executor, and a task that kills its worker every time fails the run with a clear
error while every other task's result is kept (issue #22)."""
import os
from pathlib import Path

import pandas as pd
import pytest

import confbench.run as runner
from confbench.config import DatasetSpec, MethodSpec, RunConfig
from confbench.errors import ConfbenchError
from confbench.executors import ProcessExecutor

from synth import make_folder_dataset
from helpers import ctrl_c  # noqa: E402  (tests/ is on sys.path: no insert)

from confbench.results.compare import TIMING_COLUMNS as TIMING  # noqa: E402
MARKER_ENV = "CONFBENCH_TEST_POOL_KILL_MARKER"


def _cfg(root):
    return RunConfig(datasets=[DatasetSpec(name="folder", root=str(root), label="synth")],
                     inputs=[{"name": "sgbm"}], methods=[MethodSpec("da")], reldepth="none", warmup=0, repeats=1)


def _frame(p):
    df = pd.read_csv(p)
    return df.drop(columns=[c for c in TIMING if c in df.columns])


def kill_worker_once(task):
    """Kills its own worker process (like kill -9) the first time it sees frame f001."""
    marker = Path(os.environ[MARKER_ENV])
    if task.frame.frame_id == "f001" and not marker.exists():
        marker.write_text("killed")
        os._exit(1)
    return runner.run_task(task)


def kill_worker_always(task):
    if task.frame.frame_id == "f001":
        os._exit(1)
    return runner.run_task(task)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("pool"), n=3)


def test_dead_worker_task_is_rerun_on_a_fresh_pool(dataset, tmp_path, monkeypatch):
    import confbench.run.execute as execute

    ref = runner.run(_cfg(dataset), tmp_path / "ref", progress=False, log=None)
    marker = tmp_path / "marker"
    monkeypatch.setenv(MARKER_ENV, str(marker))
    monkeypatch.setattr(execute, "run_task", kill_worker_once)
    ex = ProcessExecutor(2, retries=2)
    out = runner.run(_cfg(dataset), tmp_path / "killed", executor=ex, progress=False, log=None)
    assert marker.exists()                      # a worker really died
    assert ex.restarts >= 1                     # and a fresh pool took over
    pd.testing.assert_frame_equal(_frame(ref / "per_frame.csv"), _frame(out / "per_frame.csv"), check_exact=True)


def test_a_task_that_always_kills_its_worker_fails_after_the_retries(dataset, tmp_path, monkeypatch):
    import confbench.run.execute as execute

    monkeypatch.setattr(execute, "run_task", kill_worker_always)
    out = tmp_path / "always"
    with pytest.raises(ConfbenchError, match=r"1 task\(s\) failed.*f001.*died on each of 2 attempts"):
        runner.run(_cfg(dataset), out, executor=ProcessExecutor(2, retries=1), progress=False, log=None)
    done = sorted(p.parent.name for p in (out / "tasks").rglob("frame.json"))
    assert done == ["f000", "f002"]  # the other tasks' results were stored


def test_ctrl_c_stops_the_pool_cleanly(tmp_path):
    """SIGINT to `confbench run --executor processes` (driver only, SIGINT inherited ignored): exit
    130 at once, not when the running tasks end; the pool's workers gone; the finished task kept
    (tests/helpers/ctrl_c.py, as for the Dask executor)."""
    ctrl_c.check_ctrl_c(tmp_path, "processes")
