"""Whether this process's C allocator keeps freed large blocks for reuse (``--allocator``).

glibc's malloc serves each block above its mmap threshold (128 KiB, rising to at most 32 MiB as
blocks are freed) with fresh pages from the system and unmaps them when the block is freed.
Every frame of a run allocates such blocks again: a KITTI frame's cost volume (341 MB), every
layer's activations in onnxruntime (its memory arena is off, see
:mod:`confbench.models.sessions`). Each page of them is then faulted in and zeroed by the
kernel again, frame after frame (``benchmarks/default_run.py`` prints the system time of the
default run per policy; figures in docs/performance.md and benchmarks/history/performance-log.md).

Policies:

* ``reuse`` (the default of ``confbench run`` and of the executors): blocks up to
  :data:`MMAP_THRESHOLD` come from the heap and a freed block stays there for the next one
  (``mallopt(M_MMAP_THRESHOLD)``, ``mallopt(M_TRIM_THRESHOLD)``). The process keeps the
  memory of its largest frame until it ends instead of returning it after each frame; results
  are the same bit for bit, only time changes. Applied in the process that computes (serial:
  this one; each worker of ``processes`` / ``dask``). Without glibc (macOS, Windows, musl) it
  changes nothing and the run's record says so.
* ``system``: the allocator's own defaults (nothing is changed).

:func:`apply` sets a policy and returns what the run records; glibc cannot go back to its
dynamic threshold once set, so ``system`` after ``reuse`` in one process records that
``reuse`` is still in force.
"""
from __future__ import annotations

import ctypes
import platform
import threading

from .errors import ConfigError

POLICIES = ("reuse", "system")
#: blocks up to this many bytes come from the heap under ``reuse`` (1 GiB)
MMAP_THRESHOLD = 1 << 30
#: free memory at the top of the heap kept before it is returned (the largest value mallopt takes)
TRIM_THRESHOLD = (1 << 31) - 1
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's <malloc.h>
_LOCK = threading.Lock()
_IN_FORCE = {"policy": "system"}


def _glibc():
    """(libc handle, "glibc X.Y") when this process runs on glibc, else (None, what it runs on)."""
    name, version = platform.libc_ver()
    if name != "glibc":
        return None, f"{platform.system()} C library ({name or 'not glibc'})"
    try:
        libc = ctypes.CDLL(None)  # the symbols already loaded in this process, glibc's among them
        libc.mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
        return libc, f"glibc {version}"
    except (OSError, AttributeError) as exc:
        return None, f"glibc {version} without mallopt ({exc})"


def check_policy(policy: str) -> str:
    """``policy`` if it is one of :data:`POLICIES`, else a one-line ConfigError."""
    if policy not in POLICIES:
        raise ConfigError(f"--allocator {policy!r} is not one of {', '.join(POLICIES)}")
    return policy


def apply(policy: str) -> dict:
    """Put ``policy`` in force in this process (idempotent); returns :func:`record` of what is
    in force then."""
    check_policy(policy)
    with _LOCK:
        libc, what = _glibc()
        if policy == "reuse" and libc is not None and _IN_FORCE["policy"] != "reuse":
            if libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) != 1 or libc.mallopt(_M_TRIM_THRESHOLD,
                                                                                     TRIM_THRESHOLD) != 1:
                return {"policy": "system", "requested": policy, "allocator": what,
                        "note": "mallopt refused the thresholds: the allocator's defaults"}
            _IN_FORCE["policy"] = "reuse"
        if policy == "system" and _IN_FORCE["policy"] == "reuse":
            return {**record("reuse"), "requested": policy,
                    "note": "reuse was set earlier in this process; glibc cannot restore its defaults"}
        return record(policy)


def in_force() -> str:
    """The policy in force in this process (``system`` until :func:`apply` set ``reuse``)."""
    return _IN_FORCE["policy"]


def record(policy: str) -> dict:
    """What ``policy`` is in a fresh process on this host (a worker), as the run records it:
    ``policy`` in force, ``allocator`` ("glibc 2.36", ...), for ``reuse`` the two thresholds in
    bytes; ``requested`` and a ``note`` where it differs from ``policy`` (no glibc)."""
    check_policy(policy)
    libc, what = _glibc()
    if policy == "reuse" and libc is None:
        return {"policy": "system", "requested": policy, "allocator": what,
                "note": "not glibc: the allocator's defaults"}
    rec = {"policy": policy, "allocator": what}
    if policy == "reuse":
        rec.update(mmap_threshold_bytes=MMAP_THRESHOLD, trim_threshold_bytes=TRIM_THRESHOLD)
    return rec
