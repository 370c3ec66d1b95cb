"""Executors: how the runner maps independent tasks onto workers.

An executor has ``map_unordered(fn, tasks)`` yielding ``(task, fn(task))`` as
tasks finish, and ``describe()`` for run.json. The driver alone writes the
results folder, so every executor gives the same files (timings aside).

* ``serial`` (default): in this process, in task order.
* ``processes``: a local process pool of N workers; each worker's numeric
  libraries are capped at ``threads_per_worker`` threads so workers do not
  oversubscribe the cores.
"""
from __future__ import annotations

import os
from typing import Any, Callable, Iterable, Iterator, Tuple

from .errors import ConfigError

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def cap_threads(n: int) -> None:
    """Limit this process's numeric libraries to ``n`` threads (call before heavy imports)."""
    for v in THREAD_VARS:
        os.environ[v] = str(n)
    os.environ["CONFBENCH_ORT_THREADS"] = str(n)
    try:
        import cv2

        cv2.setNumThreads(n)
    except Exception:
        pass
    try:
        import numba

        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    except Exception:
        pass


class SerialExecutor:
    name = "serial"

    def map_unordered(self, fn: Callable, tasks: Iterable) -> Iterator[Tuple[Any, Any]]:
        for t in tasks:
            yield t, fn(t)

    def describe(self) -> dict:
        return {"type": "serial"}


def _init_worker(threads: int) -> None:
    cap_threads(threads)


class ProcessExecutor:
    """A local process pool; results come back in completion order."""

    name = "processes"

    def __init__(self, workers: int = 2, threads_per_worker: int = 1):
        if workers < 1:
            raise ConfigError("--workers must be >= 1")
        self.workers, self.threads = workers, threads_per_worker

    def map_unordered(self, fn, tasks):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        tasks = list(tasks)
        if not tasks:
            return
        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(self.threads,)) as pool:
            futs = {pool.submit(fn, t): t for t in tasks}
            failures = []
            try:
                for f in as_completed(futs):
                    # drop the finished future at once: it holds its result (the task's pixel
                    # arrays), and keeping all of them made the driver's memory grow with the tasks
                    task = futs.pop(f)
                    try:
                        res = f.result()
                    except Exception as exc:  # a crashed worker or a bug: report, keep the rest
                        failures.append((getattr(task, "key", "?"), f"{type(exc).__name__}: {exc}"))
                        continue
                    del f
                    yield task, res
                    del res
            except BaseException:
                for f in futs:
                    f.cancel()
                raise
        if failures:
            from .errors import ConfbenchError

            raise ConfbenchError(f"{len(failures)} task(s) failed (finished tasks are saved; rerun to resume): "
                                 + "; ".join(f"{k}: {e}" for k, e in failures[:5]))

    def describe(self) -> dict:
        return {"type": "processes", "workers": self.workers, "threads_per_worker": self.threads}


def make_executor(name: str = "serial", workers: int = 1, threads_per_worker: int = 1, scheduler: str = None):
    if name == "serial":
        return SerialExecutor()
    if name == "processes":
        return ProcessExecutor(workers, threads_per_worker)
    if name == "dask":
        try:
            from .dask_executor import DaskExecutor
        except ModuleNotFoundError as exc:
            raise ConfigError(f"--executor dask needs the [distributed] extra: pip install 'confbench[distributed]' ({exc})")
        return DaskExecutor(workers=workers, threads_per_worker=threads_per_worker, scheduler=scheduler)
    raise ConfigError(f"unknown executor '{name}' (serial, processes, dask)")
