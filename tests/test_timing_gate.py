"""Table III measures the method: no method is timed while another task computes beside it (the
host-wide timing gate, any executor), first calls are excluded by a warm-up at each frame size, and
run.json says how timing was done."""
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from confbench.timing import TimingGate, fcntl, time_call

pytestmark = pytest.mark.skipif(fcntl is None, reason="the gate needs fcntl (POSIX)")

HOLDER = """
import sys, time
from pathlib import Path
from confbench.timing import TimingGate
folder, ready, release = sys.argv[1:]
with TimingGate(folder).computing():
    Path(ready).write_text("1")
    while not Path(release).exists():
        time.sleep(0.01)
"""


def _holder(tmp_path: Path, name: str):
    ready, release = tmp_path / f"{name}.ready", tmp_path / f"{name}.release"
    p = subprocess.Popen([sys.executable, "-c", HOLDER, str(tmp_path), str(ready), str(release)])
    for _ in range(2000):
        if ready.exists() or p.poll() is not None:
            break
        time.sleep(0.01)
    assert ready.exists(), "the holder process did not start computing"
    return p, release


def _in_thread(fn):
    entered = threading.Event()

    def body():
        fn(entered)

    t = threading.Thread(target=body, daemon=True)
    t.start()
    return t, entered


def test_a_timed_call_waits_for_another_process_that_computes(tmp_path):
    gate = TimingGate(str(tmp_path))
    p, release = _holder(tmp_path, "b")
    try:
        def timed(entered):
            with gate.computing(), gate.timing():
                entered.set()

        t, entered = _in_thread(timed)
        assert not entered.wait(0.5), "timed while another process computed"
        release.write_text("1")
        assert entered.wait(30), "the timed call never started after the other task finished"
        t.join(30)
    finally:
        release.write_text("1")
        p.wait(30)


def test_a_waiting_timer_is_not_starved_by_new_computations(tmp_path):
    """While a timer waits, a task that starts computing waits behind it (the turnstile)."""
    gate = TimingGate(str(tmp_path))
    p, release = _holder(tmp_path, "b")
    order = []
    try:
        def timed(entered):
            with gate.timing():
                order.append("timed")
                entered.set()

        t, timer_in = _in_thread(timed)
        time.sleep(0.3)                      # the timer now holds the turnstile and waits for b

        def compute(entered):
            with gate.computing():
                order.append("computed")
                entered.set()

        c, compute_in = _in_thread(compute)
        assert not compute_in.wait(0.5) and not timer_in.is_set()
        release.write_text("1")
        assert timer_in.wait(30) and compute_in.wait(30)
        assert order == ["timed", "computed"]
        t.join(30)
        c.join(30)
    finally:
        release.write_text("1")
        p.wait(30)


def test_warmups_run_outside_the_exclusive_section():
    events = []

    class Gate:
        def __enter__(self):
            events.append("enter")

        def __exit__(self, *a):
            events.append("exit")

    _, st = time_call(lambda: events.append("call"), warmup=2, repeats=3, exclusive=Gate)
    assert events == ["call", "call", "enter", "call", "call", "call", "exit"]
    assert st["min_s"] <= st["median_s"] <= st["max_s"] and st["warmup"] == 2


CALLS = []


def _count_calls(inputs):
    CALLS.append(inputs.disparity.shape)
    return np.zeros(inputs.disparity.shape, np.float32)


def test_a_warmup_at_each_frame_size(tmp_path, monkeypatch):
    """The first call of a method at each new frame size in a process is an untimed warm-up."""
    import confbench.run as runner
    from confbench.config import DatasetSpec, MethodSpec, RunConfig
    from confbench.methods import register_method
    from confbench.run import execute
    from synth import make_folder_dataset

    register_method("_count_calls", family="other", needs={"disparity"})(_count_calls)   # undone after the test
    monkeypatch.setattr(execute, "_WARM", set())
    a = make_folder_dataset(tmp_path / "a", n=2, shape=(72, 104))
    b = make_folder_dataset(tmp_path / "b", n=2, shape=(64, 96))
    cfg = RunConfig(datasets=[DatasetSpec(name="folder", root=str(a), label="A"),
                              DatasetSpec(name="folder", root=str(b), label="B")],
                    inputs=[{"name": "sgbm"}], methods=[MethodSpec("_count_calls")], warmup=1, repeats=1, n_boot=0)
    CALLS.clear()
    runner.run(cfg, tmp_path / "run", progress=False, log=None)
    # per size: one warm-up + one timed call per frame (a warm-up only once per process would give 5)
    assert sorted(CALLS) == sorted([(72, 104)] * 3 + [(64, 96)] * 3), CALLS


def test_run_json_says_how_timing_was_done():
    from confbench.run.driver import timing_record

    rec = timing_record(1, 3)
    assert "warm-up" in rec["first_calls_excluded"] and "frame size" in rec["first_calls_excluded"]
    assert "no other confbench task on this host computes" in rec["isolation"]
    assert "NOTHING" in timing_record(0, 1)["first_calls_excluded"]


def test_isolation_can_be_turned_off_and_says_so():
    from confbench.run.driver import timing_record

    assert "NOT isolated (--no-timing-isolation)" in timing_record(1, 1, isolate=False)["isolation"]
