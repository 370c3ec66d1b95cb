"""Executors: how the runner maps independent tasks onto workers.

An executor has ``map_unordered(fn, tasks)`` yielding ``(task, fn(task))`` as
tasks finish, and ``describe()`` for run.json. The driver alone writes the
results folder, so every executor gives the same files (timings aside).

* ``serial`` (default): in this process, in task order.
* ``processes``: a local process pool of N workers; each worker's numeric
  libraries are capped at ``threads_per_worker`` threads so workers do not
  oversubscribe the cores.

Every executor puts its ``allocator`` policy (:mod:`confbench.allocator`, default ``reuse``) in
force in the processes that compute, and ``describe()`` records it.
"""
from __future__ import annotations

from typing import Any, Callable, Iterable, Iterator, Tuple

from . import allocator as _allocator
from .errors import ConfigError
from .threads import THREAD_VARS, cap_threads  # noqa: F401  (THREAD_VARS: public)

class SerialExecutor:
    """The tasks in this process, in order; ``allocator``: the policy put in force here."""
    name = "serial"

    def __init__(self, allocator: str = "reuse"):
        self.allocator = _allocator.check_policy(allocator)

    def map_unordered(self, fn: Callable, tasks: Iterable) -> Iterator[Tuple[Any, Any]]:
        _allocator.apply(self.allocator)
        for t in tasks:
            yield t, fn(t)

    def describe(self) -> dict:
        """Also puts the allocator policy in force (the driver describes the run before its tasks)."""
        return {"type": "serial", "allocator": _allocator.apply(self.allocator)}


def _init_worker(threads: int, allocator: str = "reuse") -> None:
    cap_threads(threads)
    _allocator.apply(allocator)


class ProcessExecutor:
    """A local process pool; results come back in completion order.

    A worker that dies (killed, out of memory) breaks the pool. The tasks that were running then
    are *suspects*: each is run again alone on a fresh pool (so a task that kills its worker
    cannot take others down with it), at most ``retries`` more times; the tasks not started yet
    continue in parallel afterwards. Finished tasks are never recomputed."""

    name = "processes"

    def __init__(self, workers: int = 2, threads_per_worker: int = 1, retries: int = 2, allocator: str = "reuse"):
        if workers < 1:
            raise ConfigError("--workers must be >= 1")
        self.workers, self.threads, self.retries = workers, threads_per_worker, retries
        self.allocator = _allocator.check_policy(allocator)
        #: number of fresh pools started after a worker died
        self.restarts = 0

    def map_unordered(self, fn, tasks):
        from collections import deque

        from .errors import ConfbenchError

        state = {"pending": deque(enumerate(tasks)), "suspects": deque(), "attempts": {}, "failures": []}
        while state["pending"] or state["suspects"]:
            yield from self._one_pool(fn, state)
        if state["failures"]:
            f = state["failures"]
            raise ConfbenchError(f"{len(f)} task(s) failed (finished tasks are saved; rerun to resume): "
                                 + "; ".join(f"{k}: {e}" for k, e in f[:5]))

    def _next(self, state, in_flight: int):
        """The next (index, task) to submit, or None: suspects one at a time and alone."""
        if state["suspects"]:
            return state["suspects"].popleft() if in_flight == 0 else None
        if state["pending"] and in_flight < self.workers:
            return state["pending"].popleft()
        return None

    def _one_pool(self, fn, state):
        """Run tasks on one fresh pool until it breaks or nothing is left."""
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool

        ctx = mp.get_context("spawn")
        lost = []
        with ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(self.threads, self.allocator)) as pool:
            running = {}
            try:
                while True:
                    nxt = self._next(state, len(running))
                    while nxt is not None:
                        try:
                            running[pool.submit(fn, nxt[1])] = nxt
                        except BrokenProcessPool:   # broke since the last wait: this task never started
                            state["pending"].appendleft(nxt)
                            lost.append(None)
                            break
                        nxt = self._next(state, len(running))
                    if lost or not running:
                        break
                    done, _ = wait(running, return_when=FIRST_COMPLETED)
                    for f in done:
                        # drop the finished future at once: it holds the task's pixel arrays
                        i, task = running.pop(f)
                        try:
                            res = f.result()
                        except BrokenProcessPool:
                            lost.append((i, task))
                            continue
                        except Exception as exc:  # a bug in the task function: report, keep the rest
                            state["failures"].append((getattr(task, "key", "?"), f"{type(exc).__name__}: {exc}"))
                            continue
                        del f
                        yield task, res
                        del res
                    if lost:
                        break
            except BaseException:  # Ctrl-C (KeyboardInterrupt), the generator closed early
                _stop_pool(pool)
                raise
        lost = [x for x in lost if x is not None] + list(running.values())  # the broken pool's running tasks too
        if lost:
            self.restarts += 1
            for i, task in lost:
                state["attempts"][i] = state["attempts"].get(i, 0) + 1
                if state["attempts"][i] > self.retries:
                    state["failures"].append((getattr(task, "key", "?"), f"its worker process died on each of "
                                                                         f"{self.retries + 1} attempts"))
                else:
                    state["suspects"].append((i, task))

    def describe(self) -> dict:
        return {"type": "processes", "workers": self.workers, "threads_per_worker": self.threads,
                "retries": self.retries, "allocator": _allocator.record(self.allocator)}


def _stop_pool(pool, grace: float = 3.0) -> None:
    """Stop a process pool at once: cancel what has not started and terminate the worker processes
    (their running tasks are abandoned; finished tasks were already written by the driver), instead
    of the pool's exit waiting for every running task to end."""
    from .interrupt import sigint_ignored

    with sigint_ignored():
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(grace)
            if p.is_alive():
                p.kill()
                p.join(grace)


def make_executor(name: str = "serial", workers: int = 1, threads_per_worker: int = 1, scheduler: str = None,
                  allocator: str = "reuse"):
    if name == "serial":
        return SerialExecutor(allocator)
    if name == "processes":
        return ProcessExecutor(workers, threads_per_worker, allocator=allocator)
    if name == "dask":
        try:
            from .dask_executor import DaskExecutor
        except ModuleNotFoundError as exc:
            raise ConfigError(f"--executor dask needs the [distributed] extra: pip install 'confbench[distributed]' ({exc})")
        return DaskExecutor(workers=workers, threads_per_worker=threads_per_worker, scheduler=scheduler,
                            allocator=allocator)
    raise ConfigError(f"unknown executor '{name}' (serial, processes, dask)")
