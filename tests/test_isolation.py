"""Crash-isolated methods (confbench.isolation): a segfault fails that method on that frame only.

The test methods are module functions (the child process and the process workers import them
by name); ``_test_segv_on_f001`` kills its process with SIGSEGV on frame f001, as a native bug
would; ``_test_isolated_ok`` returns a deterministic map; ``_test_isolated_raises`` raises.
"""
import os
import signal
import zlib

import numpy as np
import pytest

import confbench.results as results
import confbench.run as runner
from confbench.config import DatasetSpec, MethodSpec, RunConfig
from confbench.executors import ProcessExecutor, SerialExecutor
from confbench.frame import Inputs
from confbench.isolation import IsolatedMethodDied, IsolatedMethodError, call_isolated
from confbench.methods import get_method, register_method

from synth import make_folder_dataset

NAMES = ("_test_segv_on_f001", "_test_isolated_ok", "_test_isolated_raises")
SLOW = "_test_isolated_sleeps"


def _conf(inputs):
    rng = np.random.default_rng(zlib.crc32((inputs.frame_id or "").encode()))
    return rng.random(inputs.shape).astype(np.float32)


def _segv_on_f001(inputs):
    """Dies of SIGSEGV on f001 (stands for a native-code crash); a random map elsewhere."""
    if inputs.frame_id == "f001":
        os.kill(os.getpid(), signal.SIGSEGV)
    return _conf(inputs)


def _isolated_ok(inputs):
    """A deterministic map, computed in the child (its pid differs from the test's)."""
    assert os.getpid() != int(os.environ["CB_TEST_PARENT_PID"]), "ran in the test process, not a child"
    return _conf(inputs)


def _isolated_raises(inputs):
    """Raises on f002."""
    if inputs.frame_id == "f002":
        raise ValueError("boom on f002")
    return _conf(inputs)


def _sleeps(inputs):
    """Writes its pid to $CB_TEST_PID_FILE, then sleeps 60 s (stands for a long native call)."""
    import time

    with open(os.environ["CB_TEST_PID_FILE"], "w") as fh:
        fh.write(str(os.getpid()))
    time.sleep(60)
    return _conf(inputs)


@pytest.fixture(scope="module", autouse=True)
def _test_methods():
    from confbench.methods.base import METHODS

    os.environ["CB_TEST_PARENT_PID"] = str(os.getpid())  # process workers inherit it: their child differs too
    for name, fn in zip((*NAMES, SLOW), (_segv_on_f001, _isolated_ok, _isolated_raises, _sleeps)):
        register_method(name, family="other", needs={"disparity"}, crash_isolated=True)(fn)
    yield
    for name in (*NAMES, SLOW):
        METHODS._items.pop(name, None)
        METHODS._meta.pop(name, None)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("synth"), n=3, shape=(24, 40))


def _cfg(root):
    return RunConfig(datasets=[DatasetSpec(name="folder", root=str(root), label="synth")],
                     inputs=[{"name": "sgbm"}], methods=[MethodSpec(m) for m in ("da", *NAMES)],
                     reldepth={"type": "simulated", "strength": 0.3, "seed": 0}, warmup=0, repeats=1)


def test_call_isolated_reports_the_death_and_recovers():
    inp = Inputs(disparity=np.ones((6, 8), np.float32), dataset="synth", frame_id="f001")
    with pytest.raises(IsolatedMethodDied, match=r"^the process running _test_segv_on_f001 died with signal 11 "
                                                 r"\(SIGSEGV\) on synth/f001 \(last Python frame: _segv_on_f001 "
                                                 r"in \S*tests/test_isolation.py:\d+\); the method fails on this frame"):
        call_isolated(get_method("_test_segv_on_f001"), inp, 0, 1)
    inp.frame_id = "f000"  # a fresh child serves the next call
    conf, t = call_isolated(get_method("_test_segv_on_f001"), inp, 1, 2)
    np.testing.assert_array_equal(conf, _conf(inp))
    assert t["repeats"] == 2 and t["warmup"] == 1 and t["median_s"] >= 0
    warm = [call_isolated(get_method("_test_segv_on_f001"), inp, 1, 1, warm_key="k")[1]["warmup"] for _ in range(2)]
    assert warm == [1, 0]  # warm-ups once per key in a child
    inp.frame_id = "f002"
    with pytest.raises(IsolatedMethodError, match=r"^ValueError: boom on f002$"):
        call_isolated(get_method("_test_isolated_raises"), inp, 0, 1)


def _executor(name):
    if name == "dask":
        from confbench.dask_executor import DaskExecutor

        return DaskExecutor(workers=2)
    return SerialExecutor() if name == "serial" else ProcessExecutor(2)


@pytest.mark.parametrize("executor", ["serial", "processes", "dask"])
def test_a_segfaulting_method_fails_one_task_and_the_run_saves_the_rest(dataset, tmp_path, executor):
    ex = _executor(executor)
    out = runner.run(_cfg(dataset), tmp_path / "run", executor=ex, progress=False, log=None, check=False)
    meta, pf, sm, _ = results.read_results(out)
    bad = pf[pf.status != "ok"]
    assert sorted(zip(bad.method, bad.frame)) == [("_test_isolated_raises", "f002"), ("_test_segv_on_f001", "f001")]
    segv = bad[bad.method == "_test_segv_on_f001"].reason.iloc[0]
    assert segv.startswith("the process running _test_segv_on_f001 died with signal 11 (SIGSEGV) on synth/f001"), segv
    assert bad[bad.method == "_test_isolated_raises"].reason.iloc[0] == "ValueError: boom on f002"
    assert set(bad.status) == {"failed"} and len(meta["failures"]) == 2
    ok = pf[pf.status == "ok"]
    assert len(ok) == 3 * 5 - 2  # 3 frames x (4 methods + optimal), less the two failures
    assert {"da", *NAMES, "optimal"} <= set(sm.method)
    rec = {m["name"]: m for m in meta["methods"]} if isinstance(meta["methods"], list) else meta["methods"]
    assert "child's compute time" in str(rec["_test_isolated_ok"]) and "isolation" not in str(rec["da"])


def test_ctrl_c_during_an_isolated_call_ends_the_child(tmp_path, monkeypatch):
    import threading
    import time

    pid_file = tmp_path / "pid"
    monkeypatch.setenv("CB_TEST_PID_FILE", str(pid_file))
    inp = Inputs(disparity=np.ones((6, 8), np.float32), dataset="synth", frame_id="f000")

    def interrupt_when_started():
        for _ in range(300):
            if pid_file.exists() and pid_file.read_text():
                break
            time.sleep(0.05)
        os.kill(os.getpid(), signal.SIGINT)  # as a Ctrl-C: to the process, whichever thread gets it

    # a Ctrl-C raises KeyboardInterrupt here even in a pytest-xdist worker (which ignores SIGINT)
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        threading.Thread(target=interrupt_when_started, daemon=True).start()
        t0 = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            call_isolated(get_method(SLOW), inp, 0, 1)
    finally:
        signal.signal(signal.SIGINT, old)
    assert time.monotonic() - t0 < 30, "the interrupt waited for the child's call to end"
    pid = int(pid_file.read_text())
    with pytest.raises(ProcessLookupError):  # killed and reaped, not left computing
        os.kill(pid, 0)


def test_a_method_the_child_cannot_import_fails_clearly_and_the_next_call_works(tmp_path, monkeypatch):
    import importlib
    import sys

    from confbench.methods.base import METHODS

    inp = Inputs(disparity=np.ones((6, 8), np.float32), dataset="synth", frame_id="f000")
    call_isolated(get_method("_test_isolated_ok"), inp, 0, 1)  # the child exists, with today's sys.path
    (tmp_path / "cb_only_in_parent.py").write_text(
        "import numpy as np\n\ndef conf(inputs):\n    return np.ones(inputs.shape, np.float32)\n")
    monkeypatch.syspath_prepend(str(tmp_path))  # after the child started: it cannot import the module
    mod = importlib.import_module("cb_only_in_parent")
    register_method("_test_parent_only", family="other", crash_isolated=True)(mod.conf)
    try:
        with pytest.raises(IsolatedMethodError, match=r"^ModuleNotFoundError: in the child process, reading the "
                                                      r"request: No module named 'cb_only_in_parent'"):
            call_isolated(get_method("_test_parent_only"), inp, 0, 1)
        conf, _ = call_isolated(get_method("_test_isolated_ok"), inp, 0, 1)  # a fresh child serves the next call
        np.testing.assert_array_equal(conf, _conf(inp))
    finally:
        METHODS._items.pop("_test_parent_only", None)
        METHODS._meta.pop("_test_parent_only", None)
        sys.modules.pop("cb_only_in_parent", None)
