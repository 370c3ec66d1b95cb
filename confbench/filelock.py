"""An exclusive lock between processes on one file (``fcntl.flock`` on POSIX, ``msvcrt.locking``
on Windows), for work done once per user and cached: the first process does it, the others
wait and then read what it stored (e.g. DDCV's per-host dispatch measurement, which the workers
of a process pool on a fresh install would otherwise all time at once, disturbing each other's
timings)."""
from __future__ import annotations

import contextlib
import os
from pathlib import Path


@contextlib.contextmanager
def exclusive(path):
    """Hold an exclusive lock on ``path`` (created, with its folder, if absent; never removed:
    removing a lock file another process holds would let a third one lock a new file) for the
    ``with`` block; blocks until the lock is free. Raises OSError if the file cannot be made."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        _lock(fd)
        try:
            yield
        finally:
            _unlock(fd)
    finally:
        os.close(fd)


try:
    import fcntl

    def _lock(fd):
        fcntl.flock(fd, fcntl.LOCK_EX)

    def _unlock(fd):
        fcntl.flock(fd, fcntl.LOCK_UN)
except ImportError:  # Windows
    import msvcrt
    import time

    def _lock(fd):
        while True:
            try:
                msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
                return
            except OSError:
                time.sleep(0.05)

    def _unlock(fd):
        os.lseek(fd, 0, os.SEEK_SET)
        msvcrt.locking(fd, msvcrt.LK_UNLCK, 1)
