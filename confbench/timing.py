"""Time-per-megapixel harness and machine description.

Times a callable with warm-up runs and N timed repeats and reports the median
wall time (``time.perf_counter``). Only the call is timed: file I/O happens
before (inputs are already in memory) and after. Machine facts (CPU model,
threads, library versions, onnxruntime providers) go into every run.json.
"""
from __future__ import annotations

import contextlib
import os
import platform
import statistics
import threading
import time
from typing import Any, Callable, ContextManager, Dict, Optional, Tuple


def time_call(fn: Callable[[], Any], warmup: int = 1, repeats: int = 3,
              exclusive: Optional[Callable[[], ContextManager]] = None) -> Tuple[Any, Dict[str, float]]:
    """Run ``fn`` ``warmup`` times untimed, then ``repeats`` times timed.

    Returns ``(last_result, stats)`` with ``stats`` = ``median_s``, ``min_s``, ``max_s`` (wall),
    ``cpu_median_s`` (``time.process_time``: CPU of all threads of this process),
    ``repeats``, ``warmup``. ``repeats`` must be >= 1. ``exclusive`` (e.g. :meth:`TimingGate.timing`)
    is entered around the timed repeats only: warm-ups run beside other work.
    """
    if repeats < 1:
        raise ValueError("repeats must be >= 1")
    result = None
    for _ in range(max(0, warmup)):
        result = fn()
    times, cpus = [], []
    with (exclusive() if exclusive is not None else contextlib.nullcontext()):
        for _ in range(repeats):
            c0, t0 = time.process_time(), time.perf_counter()
            result = fn()
            times.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
    return result, {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times),
                    "cpu_median_s": statistics.median(cpus), "repeats": repeats, "warmup": warmup}


class TimingGate:
    """Host-wide rule that no method is timed while another confbench task computes beside it.

    A writer-preferring readers-writer lock on two files in the system temp folder (``fcntl.flock``,
    released by the kernel if a process dies): a task holds the lock SHARED while it computes
    (:meth:`computing`); a timed call takes it EXCLUSIVE (:meth:`timing`), so it starts only when
    every other task of every confbench process on this host has reached a timed call of its own
    or finished, and none starts computing until it is done. New shared holders pass a turnstile
    that a waiting timer holds, so timers are not starved. Where ``fcntl`` is missing (Windows)
    nothing is locked, and :meth:`describe` (recorded in run.json) says so.
    """

    def __init__(self, folder: Optional[str] = None):
        import tempfile

        self.folder = folder or tempfile.gettempdir()
        self._local = threading.local()

    def _open(self, name: str) -> int:
        return os.open(os.path.join(self.folder, f"confbench-timing.{name}"), os.O_RDONLY | os.O_CREAT, 0o666)

    def describe(self) -> str:
        if fcntl is None:
            return "NOT isolated: no fcntl on this platform, so other tasks may compute beside a timed call"
        return ("a method is timed only while no other confbench task on this host computes (a host-wide "
                "readers-writer lock in the system temp folder: tasks compute under a shared lock, each timed "
                "call takes it exclusively)")

    @contextlib.contextmanager
    def _turnstile(self):
        fd = self._open("turnstile")
        try:
            _flock(fd, "ex")
            yield
        finally:
            os.close(fd)

    @contextlib.contextmanager
    def computing(self):
        """Hold the lock shared for the ``with`` block (one task's computation)."""
        fd = self._open("lock")
        try:
            with self._turnstile():
                _flock(fd, "sh")
            self._local.fd = fd
            yield
        finally:
            self._local.fd = None
            os.close(fd)

    @contextlib.contextmanager
    def timing(self):
        """Hold the lock exclusively for the ``with`` block (inside :meth:`computing` or not)."""
        held = getattr(self._local, "fd", None)
        fd = held if held is not None else self._open("lock")
        try:
            if held is not None:
                _flock(fd, "un")
            with self._turnstile():
                _flock(fd, "ex")
                try:
                    yield
                finally:
                    _flock(fd, "sh" if held is not None else "un")
        finally:
            if held is None:
                os.close(fd)


try:
    import fcntl

    def _flock(fd: int, how: str) -> None:
        fcntl.flock(fd, {"sh": fcntl.LOCK_SH, "ex": fcntl.LOCK_EX, "un": fcntl.LOCK_UN}[how])
except ImportError:  # Windows: no shared locks; the gate does nothing and says so
    fcntl = None

    def _flock(fd: int, how: str) -> None:
        return None


#: the gate of this process (one per process; the lock files are shared by every process)
GATE = TimingGate()


def ms_per_megapixel(seconds: float, shape) -> float:
    """Milliseconds per megapixel (1 MP = 10**6 pixels) for a (H, W[, ...]) map."""
    h, w = int(shape[0]), int(shape[1])
    return seconds * 1e3 / (h * w / 1e6)


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def thread_settings() -> Dict[str, Any]:
    """Threads that the numeric libraries in use will run with."""
    info: Dict[str, Any] = {"cpu_count": os.cpu_count()}
    for var in ("OMP_NUM_THREADS", "NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        if var in os.environ:
            info[var] = os.environ[var]
    try:
        import numba

        info["numba_threads"] = numba.get_num_threads()
    except Exception:
        pass
    try:
        import cv2

        info["opencv_threads"] = cv2.getNumThreads()
    except Exception:
        pass
    return info


def library_versions() -> Dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for pkg in ("confbench", "numpy", "scipy", "opencv-python-headless", "onnxruntime", "numba",
                "pandas", "matplotlib", "scikit-image", "ai-edge-litert", "torch", "dask", "distributed"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            pass
    return out


def onnx_providers() -> list:
    try:
        import onnxruntime as ort

        return ort.get_available_providers()
    except Exception:
        return []


def gpu_name() -> str:
    """Name of an NVIDIA GPU if ``nvidia-smi`` reports one, else ''."""
    import shutil
    import subprocess

    if not shutil.which("nvidia-smi"):
        return ""
    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"],
                             capture_output=True, text=True, timeout=10)
        return out.stdout.strip().splitlines()[0] if out.returncode == 0 and out.stdout.strip() else ""
    except Exception:
        return ""


def machine_info() -> Dict[str, Any]:
    return {"host": platform.node(), "platform": platform.platform(), "cpu": cpu_model(),
            "threads": thread_settings(), "onnxruntime_providers": onnx_providers(),
            "gpu": gpu_name(), "versions": library_versions()}
