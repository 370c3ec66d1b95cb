"""Dask executor: a local 2-worker cluster on loopback gives the serial run's per_frame.csv, and a
worker killed mid-task loses nothing. Skips without the [distributed] extra."""
import os
from pathlib import Path

import pandas as pd
import pytest

import distributed  # noqa: F401  (the dev extra: a missing one fails, never skips)

import confbench.run as runner  # noqa: E402
from confbench.config import DatasetSpec, MethodSpec, RunConfig  # noqa: E402
from confbench.dask_executor import DaskExecutor  # noqa: E402

from synth import make_folder_dataset  # noqa: E402
from helpers import ctrl_c  # noqa: E402  (tests/ is on sys.path: no insert)

from confbench.results.compare import TIMING_COLUMNS as TIMING  # noqa: E402


def cfg_for(root):
    return RunConfig(datasets=[DatasetSpec(name="folder", root=str(root), label="synth")],
                     inputs=[{"name": "sgbm"}, {"name": "bm"}], methods=[MethodSpec("da"), MethodSpec("ddcv")],
                     reldepth={"type": "simulated", "strength": 0.3}, warmup=0, repeats=1)


def _frame(p):
    df = pd.read_csv(p)
    return df.drop(columns=[c for c in TIMING if c in df.columns])


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("dask"), n=2)


def test_dask_local_cluster_matches_serial(dataset, tmp_path):
    cfg = cfg_for(dataset)
    a = runner.run(cfg, tmp_path / "serial", progress=False, log=None)
    b = runner.run(cfg, tmp_path / "dask", executor=DaskExecutor(workers=2), progress=False, log=None)
    pd.testing.assert_frame_equal(_frame(a / "per_frame.csv"), _frame(b / "per_frame.csv"), check_exact=True)
    pd.testing.assert_frame_equal(_frame(a / "summary.csv"), _frame(b / "summary.csv"), check_exact=True)


MARKER_ENV = "CONFBENCH_TEST_KILL_MARKER"


def kill_worker_once(task):
    """Task function that kills its own worker process the first time it sees the second frame."""
    marker = Path(os.environ[MARKER_ENV])
    if task.frame.frame_id == "f001" and task.input_name == "sgbm" and not marker.exists():
        marker.write_text("killed")
        os._exit(1)  # like kill -9: no cleanup, no result
    return runner.run_task(task)


def test_killed_worker_loses_nothing(dataset, tmp_path, monkeypatch):
    cfg = cfg_for(dataset)
    ref = runner.run(cfg, tmp_path / "ref", progress=False, log=None)
    marker = tmp_path / "marker"
    monkeypatch.setenv(MARKER_ENV, str(marker))
    import confbench.run.execute as execute

    monkeypatch.setattr(execute, "run_task", kill_worker_once)
    out = runner.run(cfg, tmp_path / "killed", executor=DaskExecutor(workers=2, retries=2), progress=False, log=None)
    assert marker.exists()  # a worker really died
    pd.testing.assert_frame_equal(_frame(ref / "per_frame.csv"), _frame(out / "per_frame.csv"), check_exact=True)


def test_unreachable_scheduler_is_a_clear_error(dataset, tmp_path):
    from confbench.errors import ConfbenchError

    with pytest.raises(ConfbenchError, match="cannot reach the Dask scheduler"):
        runner.run(cfg_for(dataset), tmp_path / "x", executor=DaskExecutor(scheduler="tcp://127.0.0.1:9", connect_timeout="2s"),
                   progress=False, log=None)


def test_ctrl_c_stops_the_cluster_cleanly(tmp_path):
    """SIGINT to `confbench run --executor dask` (driver only, SIGINT inherited ignored): exit 130
    without waiting for the running tasks, the workers gone, the finished task kept and not
    recomputed when the same command resumes (tests/helpers/ctrl_c.py)."""
    ctrl_c.check_ctrl_c(tmp_path, "dask")
