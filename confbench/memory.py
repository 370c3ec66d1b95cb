"""Resident memory of this process, for benchmarks that report peak RSS (Linux /proc, getrusage)."""
from __future__ import annotations

import resource
import threading
from typing import Dict


def _proc_status_mb(field: str) -> float:
    """A ``/proc/self/status`` memory field (e.g. ``VmRSS``) in MiB, 0 if unavailable."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def vmrss_mb() -> float:
    """Current resident set size of this process (MiB), from /proc/self/status (0 if unavailable)."""
    return _proc_status_mb("VmRSS")


def peak_rss_mb() -> float:
    """This process's peak RSS (MiB): VmHWM, which execve resets (getrusage's ru_maxrss keeps the
    forking parent's RSS across fork + exec, so a child would report the parent's peak); getrusage
    where /proc is unavailable."""
    return _proc_status_mb("VmHWM") or maxrss_mb()


def maxrss_mb(who=resource.RUSAGE_SELF) -> float:
    """Peak RSS (MiB) from getrusage (Linux reports KiB)."""
    return resource.getrusage(who).ru_maxrss / 1024.0


class RSSSampler:
    """A daemon thread sampling VmRSS every ``interval`` s; peak per named phase (MiB)."""

    def __init__(self, interval: float = 0.05):
        self.interval, self.phase = interval, "setup"
        self.peaks: Dict[str, float] = {}
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._loop, daemon=True)

    def _loop(self):
        while not self._stop.is_set():
            self.sample()
            self._stop.wait(self.interval)

    def sample(self):
        r = vmrss_mb()
        self.peaks[self.phase] = max(self.peaks.get(self.phase, 0.0), r)

    def set_phase(self, name: str):
        self.sample()
        self.phase = name
        self.sample()

    def __enter__(self):
        self._t.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.sample()
