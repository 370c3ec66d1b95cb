"""Ctrl-C for the command line: SIGINT raises KeyboardInterrupt in the main thread while a command
runs, so the executors stop their workers and the CLI exits 130 with finished work saved."""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager


@contextmanager
def sigint_raises():
    """SIGINT raises KeyboardInterrupt for the duration, also where it was inherited as *ignored*.

    A command started in the background by a non-interactive shell (``cmd &`` in a script, a CI
    step, ``timeout -s INT``) inherits SIGINT ignored; Python then keeps it ignored and a run
    would go on and exit 0 after being told to stop. A Python handler someone installed is kept."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.getsignal(signal.SIGINT)
    replace = old in (signal.SIG_IGN, signal.SIG_DFL, None)
    if replace:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        if replace:
            signal.signal(signal.SIGINT, old)


@contextmanager
def sigint_ignored():
    """A second Ctrl-C is ignored while an executor stops its workers (a few seconds at most), so
    that the stop itself is not cut short and leaves no worker process behind."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
