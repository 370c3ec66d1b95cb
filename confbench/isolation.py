"""Crash-isolated methods: a method that can kill the interpreter runs in a child process.

A method registered with ``crash_isolated=True`` (``register_method``; Pandora's measures, and
any plugin that declares it) is not called in the process that runs the task but in a worker
child process (``python -m confbench.isolation``, one per task process, started at its first
use and kept for the next calls). If the child dies -- a segfault in native code, an abort, the
out-of-memory killer -- the method fails on that frame with :class:`IsolatedMethodDied`
("the process running pandora-risk-max died with signal 11 (SIGSEGV) on KITTI/000046: ..."),
the next call starts a fresh child, and the run goes on with every other method and frame. It
works under every executor (serial, processes, Dask): the child is a plain subprocess, not a
multiprocessing child, so a daemonic Dask worker may start it too.

Conventions:

* the child gets the parent's ``sys.path`` and allocator policy at its start, and the parent's
  environment (``os.environ``) at each call;
* timing is the child's: it runs the warm-ups (once per ``warm_key`` in that child), then (after the parent has entered the timing
  gate, :meth:`confbench.timing.TimingGate.timing`) the timed repeats, with
  :func:`confbench.timing.time_call`; sending the inputs and the map back is not counted
  (:data:`TIMING_NOTE`, recorded in run.json with the method);
* an exception in the method comes back as :class:`IsolatedMethodError` carrying the original
  type name and message (:class:`~confbench.errors.MissingInputError` as itself);
* the child's stderr goes to a temporary file that is copied to this process's stderr after each
  call, and whose faulthandler dump names the last Python frame when the child dies.
"""
from __future__ import annotations

import atexit
import os
import pickle
import signal
import subprocess
import sys
import tempfile
import threading
from typing import Any, Callable, ContextManager, Dict, Optional, Tuple

from .errors import ConfbenchError, MissingInputError

TIMING_NOTE = ("run in a child process (crash-isolated): time_ms / cpu_ms are the child's compute "
               "time; sending the inputs to it and the map back is not counted")
_LOCK = threading.Lock()
#: one child per thread of this process (a threaded Dask worker runs several tasks at once)
_WORKER: Dict[int, "_Worker"] = {}


class IsolatedMethodDied(ConfbenchError):
    """The child process running a crash-isolated method died (signal or exit) during a call."""


class IsolatedMethodError(ConfbenchError):
    """The method raised in the child: ``type_name`` and the message are the original's."""

    def __init__(self, type_name: str, message: str):
        super().__init__(f"{type_name}: {message}")
        self.type_name, self.message = type_name, message


def _signal_name(num: int) -> str:
    try:
        return signal.Signals(num).name
    except ValueError:
        return f"signal {num}"


def _last_frame(text: str) -> str:
    """The innermost Python frame of a faulthandler dump ("most recent call first"), or ''."""
    for line in text.splitlines():
        s = line.strip()
        if s.startswith('File "') and " line " in s:
            path, rest = s[6:].split('"', 1)
            func = rest.rsplit(" in ", 1)[-1]
            lineno = rest.split(" line ", 1)[1].split(" ", 1)[0]
            return f"{func} in {'/'.join(path.split('/')[-3:])}:{lineno}"
    return ""


class _Worker:
    """One child process and its two pipes (requests in, replies out) and stderr file."""

    def __init__(self):
        from . import allocator

        req_r, req_w = os.pipe()
        rep_r, rep_w = os.pipe()
        self.err = tempfile.TemporaryFile()
        self._err_seen = 0
        self.proc = subprocess.Popen([sys.executable, "-X", "faulthandler", "-m", "confbench.isolation",
                                      str(req_r), str(rep_w)], pass_fds=(req_r, rep_w),
                                     stdin=subprocess.DEVNULL, stderr=self.err)
        os.close(req_r)
        os.close(rep_w)
        self.req, self.rep = os.fdopen(req_w, "wb"), os.fdopen(rep_r, "rb")
        self.send({"sys_path": list(sys.path), "allocator": allocator.in_force()})

    def send(self, msg) -> None:
        pickle.dump(msg, self.req, protocol=pickle.HIGHEST_PROTOCOL)
        self.req.flush()

    def recv(self):
        """The next reply; waits in short polls so a Ctrl-C (delivered to any thread) is seen."""
        import select

        while not select.select([self.rep], [], [], 0.2)[0]:
            pass
        return pickle.load(self.rep)

    def forward_stderr(self) -> str:
        """Copy what the child wrote to stderr since the last call to ours; returns it."""
        self.err.seek(self._err_seen)
        raw = self.err.read()
        self._err_seen += len(raw)
        text = raw.decode(errors="replace")
        if text:
            sys.stderr.write(text)
        return text

    def stop(self) -> None:
        for f in (self.req, self.rep):
            try:
                f.close()
            except OSError:
                pass
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self.err.close()


def _worker() -> _Worker:
    """This thread's child, started if there is none or it has ended."""
    key = threading.get_ident()
    with _LOCK:
        w = _WORKER.get(key)
        if w is None or w.proc.poll() is not None:
            if w is None and not _WORKER:
                atexit.register(_stop_all)
            w = _WORKER[key] = _Worker()
        return w


def _forget(w: _Worker) -> None:
    with _LOCK:
        for k in [k for k, v in _WORKER.items() if v is w]:
            del _WORKER[k]
    w.stop()


def _stop_all() -> None:
    """At exit: end every child (each would also end at the EOF of its request pipe)."""
    for w in list(_WORKER.values()):
        _forget(w)


def _died(w: _Worker, name: str, where: str) -> IsolatedMethodDied:
    """The error for a child that died during a call (and forget the child)."""
    code = w.proc.wait()
    frame = _last_frame(w.forward_stderr())
    _forget(w)
    how = f"died with signal {-code} ({_signal_name(-code)})" if code < 0 else f"exited with code {code}"
    return IsolatedMethodDied(f"the process running {name} {how} on {where}"
                              + (f" (last Python frame: {frame})" if frame else "")
                              + "; the method fails on this frame, the run goes on")


def call_isolated(method, inputs, warmup: int, repeats: int,
                  exclusive: Optional[Callable[[], ContextManager]] = None,
                  warm_key: Any = None) -> Tuple[Any, Dict[str, float]]:
    """``time_call(lambda: method(inputs), warmup, repeats, exclusive)`` in the child process.

    ``warm_key`` (hashable, e.g. the runner's (label, params, shape)): the child skips the
    warm-ups when it has already run a call with that key (a fresh child after a crash is cold
    again, so it warms up again); None: always ``warmup`` warm-ups.

    Returns (confidence map, the child's timing stats); raises :class:`IsolatedMethodDied` when the
    child dies, :class:`IsolatedMethodError` / MissingInputError when the method raises."""
    import contextlib

    where = f"{inputs.dataset or '?'}/{inputs.frame_id or '?'}"
    w = _worker()
    try:
        w.send({"method": method, "inputs": inputs, "warmup": warmup, "repeats": repeats, "warm_key": warm_key,
                "environ": dict(os.environ)})
        reply = w.recv()
        if reply[0] == "warm":
            with (exclusive() if exclusive is not None else contextlib.nullcontext()):
                w.send("go")
                reply = w.recv()
    except (EOFError, BrokenPipeError, pickle.UnpicklingError):
        raise _died(w, method.name, where) from None
    except BaseException:  # Ctrl-C while the child computes: the child cannot be left half-way
        _forget(w)
        raise
    w.forward_stderr()
    if reply[0] == "ok":
        return reply[1], reply[2]
    _, kind, type_name, message = reply
    if kind == "fatal":  # that child ends: the next call starts a fresh one
        _forget(w)
    if kind == "missing":
        raise MissingInputError(*message)
    raise IsolatedMethodError(type_name, message)


def _reply_error(exc: BaseException, fatal: bool = False):
    """The reply for an exception; ``fatal``: the child ends after sending it."""
    if fatal:
        return ("error", "fatal", type(exc).__name__, f"in the child process, reading the request: {exc}")
    if isinstance(exc, MissingInputError):
        why = str(exc).split(": ", 1)[1] if ": " in str(exc) else None
        return ("error", "missing", type(exc).__name__, (exc.method, exc.need, why))
    return ("error", "raised", type(exc).__name__, str(exc))


def _die_with_parent() -> None:
    """Linux: the kernel kills this child when its parent dies (a terminated pool worker's child
    must not go on computing); elsewhere the child ends at the EOF of its request pipe."""
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG


def _serve(req_fd: int, rep_fd: int) -> None:
    """The child's loop: one request at a time until the parent closes its pipe."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _die_with_parent()
    req, rep = os.fdopen(req_fd, "rb"), os.fdopen(rep_fd, "wb")

    def send(msg):
        pickle.dump(msg, rep, protocol=pickle.HIGHEST_PROTOCOL)
        rep.flush()

    boot = pickle.load(req)
    sys.path[:] = boot["sys_path"]
    from . import allocator
    from .timing import time_call

    allocator.apply(boot["allocator"])
    warm = set()  # warm_keys of the calls this child has run
    while True:
        try:
            msg = pickle.load(req)
        except EOFError:
            return
        except Exception as exc:  # the request does not unpickle here (a module the child cannot import)
            send(_reply_error(exc, fatal=True))  # the rest of the stream is unreadable: end this child
            return
        if not _one_call(msg, req, send, warm, time_call):
            return


def _one_call(msg, req, send, warm: set, time_call) -> bool:
    """Serve one request (its inputs are freed on return); False when the parent said stop."""
    try:
        if os.environ != msg["environ"]:  # the parent's environment at this call
            os.environ.clear()
            os.environ.update(msg["environ"])
        method, inputs, key = msg["method"], msg["inputs"], msg["warm_key"]
        warmup = 0 if key is not None and key in warm else max(msg["warmup"], 0)
        for _ in range(warmup):
            method(inputs)
        send(("warm",))
        if pickle.load(req) != "go":
            return False
        conf, t = time_call(lambda: method(inputs), warmup=0, repeats=max(msg["repeats"], 1))
        warm.add(key)
        send(("ok", conf, {**t, "warmup": warmup}))  # the warm-ups ran above
    except Exception as exc:  # the method's own error, sent back as it is
        send(_reply_error(exc))
    return True

if __name__ == "__main__":
    _serve(int(sys.argv[1]), int(sys.argv[2]))
