"""Ctrl-C of `confbench run` with a parallel executor, checked end to end (issue #22).

A plugin method returns at once on f000 and blocks on f001/f002 until a release file appears, so
the interrupt always lands while two tasks run on two worker processes and one is finished. The
run is started as a background job of a non-interactive shell starts it, with SIGINT inherited
*ignored* (where the SIGINT used to be swallowed: the run went on and exited 0), and the SIGINT
goes to the driver only (`kill -INT`, `timeout -s INT`; the workers do not see it, unlike a
terminal's Ctrl-C). The blocked tasks are released only after the run has exited, so an exit at
all shows that nothing waited for a running task."""
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

from synth import make_folder_dataset

BLOCK_PLUGIN = """
import os, time
from pathlib import Path
import numpy as np
from confbench.methods import register_method


@register_method("_block", family="other", needs={"disparity"})
def block(inputs):
    \"\"\"Returns at once on f000; on other frames says so (with its pid) and waits for a release file.\"\"\"
    log = Path(os.environ["CB_BLOCK_DIR"])
    if inputs.frame_id != "f000":
        (log / f"waiting-{inputs.frame_id}-{os.getpid()}").write_text("")
        while not (log / "release").exists():
            time.sleep(0.05)
    (log / f"done-{inputs.frame_id}-{os.getpid()}").write_text("")
    return np.ones(inputs.shape, np.float32)
"""


def alive(pid: int) -> bool:
    """Whether a process exists and is not a zombie (an exited child not yet reaped)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return True


def wait_for(cond, what, limit=120):
    """Polls ``cond``; the limit only guards against a hang (it is no speed requirement)."""
    for _ in range(int(limit / 0.1)):
        if cond():
            return
        time.sleep(0.1)
    raise AssertionError(f"gave up waiting for {what}")


def _plugin_env(tmp_path: Path, log: Path) -> dict:
    plug = tmp_path / "plugin"
    plug.mkdir()
    (plug / "cbblock.py").write_text(BLOCK_PLUGIN)
    dist = plug / "cbblock-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: cbblock\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[confbench.methods]\n_block = cbblock\n")
    return dict(os.environ, CB_BLOCK_DIR=str(log),
                PYTHONPATH=os.pathsep.join([str(plug)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))


def _pids(log: Path) -> set:
    """The worker processes the plugin ran in (its files name them)."""
    return {int(f.name.rsplit("-", 1)[1]) for f in log.glob("*-*-*")}


def _sigint_ignored():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _interrupt(cmd, env, log: Path, out: Path):
    """Start, wait for two blocked tasks and one saved, SIGINT the driver; returns (rc, stderr, worker pids)."""
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                         preexec_fn=_sigint_ignored)
    try:
        wait_for(lambda: len(list(log.glob("waiting-*"))) == 2 and list(log.glob("done-f000-*")) or p.poll() is not None,
                 "f001 and f002 to block and f000 to finish")
        assert p.poll() is None, p.communicate()[1][-2000:]
        workers = _pids(log)
        assert len(workers) >= 2 and os.getpid() not in workers and p.pid not in workers  # real worker processes
        # frame.json is written last: it marks the task complete (a method file alone does not)
        wait_for(lambda: list(out.glob("tasks/**/f000/frame.json")), "f000's result to be saved")
        p.send_signal(signal.SIGINT)
        wait_for(lambda: p.poll() is not None, "the interrupted run to exit (its running tasks stay blocked)")
        _, err = p.communicate()
    finally:
        if p.poll() is None:  # the check failed: kill the run and its workers (orphaned, they would
            p.kill()          # hold its stdout/stderr open and communicate() would never return)
            (log / "release").write_text("")
            for w in _pids(log):
                if alive(w):
                    os.kill(w, signal.SIGKILL)
            p.communicate()
    return p.returncode, err, workers


def check_ctrl_c(tmp_path: Path, executor: str) -> None:
    """SIGINT to `confbench run --executor EXECUTOR`: exit 130 without waiting for the running
    tasks, the worker processes gone, the finished task kept and not recomputed on resume."""
    log = tmp_path / "log"
    log.mkdir()
    env = _plugin_env(tmp_path, log)
    ds = make_folder_dataset(tmp_path / "ds", n=3)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "confbench.cli", "run", "--dataset", "folder", "--root", str(ds),
           "--inputs", "sgbm", "--methods", "_block", "--reldepth", "none",
           "--executor", executor, "--workers", "2", "--out", str(out), "--no-plots",
           # two tasks must run their (blocking) method at once: timed calls are exclusive by default
           "--no-timing-isolation"]
    rc, err, workers = _interrupt(cmd, env, log, out)
    assert rc == 130, err[-2000:]
    assert "interrupted; finished work is saved" in err
    assert not list(log.glob("done-f00[12]-*"))  # the blocked tasks never finished: nothing waited for them
    assert [w for w in workers if alive(w)] == []  # gone when the run exits, not later
    # the same command resumes: exactly the two interrupted tasks are computed, f000 is not
    (log / "release").write_text("")
    for f in log.glob("*-*-*"):
        f.unlink()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    redone = sorted(f.name.split("-")[1] for f in log.glob("done-*"))
    assert redone == ["f001", "f002"], (redone, r.stderr[-2000:])
    assert re.search(r"^2 task\(s\) to compute", r.stderr, re.M), r.stderr[-2000:]
    pf = pd.read_csv(out / "per_frame.csv")
    assert sorted(pf[pf.method == "_block"].frame) == ["f000", "f001", "f002"] and set(pf.status) == {"ok"}
