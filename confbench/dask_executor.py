"""Dask executor: run confbench tasks on a ``dask.distributed`` cluster (optional extra ``[distributed]``).

``confbench run --executor dask --scheduler tcp://HOST:8786`` uses an existing
cluster; ``--executor dask --workers N`` starts a local cluster of N worker
processes on the loopback interface (closed again at the end of the run).

* Unit of work: one (dataset, frame, input network) with all its methods
  (:func:`confbench.run.run_task`); results come back to the driver, which
  alone writes the results folder — the same files as a serial run.
* Data access: workers read dataset/prediction files by path, so paths must be
  on a filesystem every worker sees. Before submitting, every worker is asked
  whether it can see the roots; one that cannot is a clear error naming the
  worker and the path.
* Threads: each worker process caps onnxruntime / numba / OpenCV / BLAS at
  ``threads_per_worker`` threads before the first task runs.
* Failures: a worker that dies mid-task makes the scheduler re-run the task on
  another worker (``retries``); a task that keeps failing is reported, and every
  finished task stays written. Ctrl-C cancels the outstanding tasks, terminates
  the local cluster's worker processes at once (running tasks are abandoned, not
  waited for) and closes the cluster; finished tasks are on disk, so rerunning
  the same command resumes without recomputing them.
"""
from __future__ import annotations

import os
from contextlib import contextmanager
from typing import Any, Callable, Iterable, Iterator, List, Optional, Tuple

from . import allocator as _allocator
from .errors import ConfbenchError, ConfigError


_CAPPED = {"n": None}


def _capped_call(fn: Callable, task: Any, threads: int, allocator: str = "reuse"):
    """Runs inside a worker: cap threads once per process, put the allocator policy in force,
    run the task, label the host."""
    import platform

    if _CAPPED["n"] != threads:
        from .threads import cap_threads

        cap_threads(threads)
        _CAPPED["n"] = threads
    _allocator.apply(allocator)
    res = fn(task)
    if isinstance(res, dict):
        res.setdefault("meta", {})["worker_host"] = platform.node()
    return res


def _can_read(paths: List[str]) -> List[str]:
    return [p for p in paths if not os.path.exists(p)]


class DaskExecutor:
    name = "dask"

    def __init__(self, workers: Optional[int] = None, threads_per_worker: int = 1, scheduler: Optional[str] = None,
                 retries: int = 2, check_paths: Iterable[str] = (), connect_timeout: str = "20s",
                 allocator: str = "reuse"):
        try:
            import distributed  # noqa: F401
        except ModuleNotFoundError as exc:
            raise ConfigError("--executor dask needs the [distributed] extra: pip install 'confbench[distributed]'") from exc
        self.workers = workers or 2
        self.threads = threads_per_worker
        self.scheduler = scheduler
        self.retries = retries
        self.check_paths = list(check_paths)
        self.failures: List[Tuple[str, str]] = []
        self.connect_timeout = connect_timeout
        self.allocator = _allocator.check_policy(allocator)
        self._open = None  # (client, cluster or None) kept after the tasks for summary_pool

    def describe(self) -> dict:
        return {"type": "dask", "scheduler": self.scheduler or "local cluster on 127.0.0.1",
                "workers": None if self.scheduler else self.workers, "threads_per_worker": self.threads,
                "retries": self.retries, "allocator": self._allocator_record()}

    def _allocator_record(self) -> dict:
        rec = _allocator.record(self.allocator)
        return {**rec, "where": "each worker; as on this host"} if self.scheduler else rec

    def _client(self):
        from distributed import Client, LocalCluster

        if self.scheduler:
            try:
                return Client(self.scheduler, timeout=self.connect_timeout), None
            except OSError as exc:
                raise ConfigError(f"cannot reach the Dask scheduler at {self.scheduler}: {exc}") from None
        cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None, silence_logs=40)
        return Client(cluster), cluster

    def map_unordered(self, fn: Callable, tasks) -> Iterator[Tuple[Any, Any]]:
        tasks = list(tasks)
        if not tasks:
            return
        client = cluster = None
        futures: list = []
        try:
            client, cluster = self._open or self._client()
            self._open = None
            self._check_workers_see(client, tasks)
            futures = client.map(_capped_call, [fn] * len(tasks), tasks, [self.threads] * len(tasks),
                                 [self.allocator] * len(tasks),
                                 pure=False, retries=self.retries)
            yield from self._collect(futures, tasks)
        except BaseException:  # Ctrl-C (KeyboardInterrupt), the generator closed early, an error
            _stop_now(client, cluster, futures)
            raise
        self._open = (client, cluster)  # pooled on next (summary_pool), then closed (close)
        if self.failures:
            lines = "; ".join(f"{k}: {e}" for k, e in self.failures[:5])
            raise ConfbenchError(f"{len(self.failures)} task(s) failed on the cluster after {self.retries} "
                                 f"retries (finished tasks are saved; rerun to resume): {lines}")

    @contextmanager
    def summary_pool(self):
        """A :class:`~confbench.results.dask_pool.DaskPool` on the client the tasks ran on (a new
        one when no task ran); the client and local cluster are closed when the block ends."""
        from .results.dask_pool import DaskPool

        try:
            if self._open is not None:
                yield DaskPool(client=self._open[0])
            else:
                with DaskPool(workers=self.workers, scheduler=self.scheduler) as pool:
                    yield pool
        finally:
            self.close()

    def close(self) -> None:
        """Close the client and local cluster kept after the tasks (nothing when none is open)."""
        client, cluster = self._open or (None, None)
        self._open = None
        for part in (client, cluster):
            if part is not None:
                part.close()

    def _check_workers_see(self, client, tasks) -> None:
        paths = sorted(set(self.check_paths) | _task_paths(tasks))
        if paths:
            missing = client.run(_can_read, paths)
            bad = {w: m for w, m in missing.items() if m}
            if bad:
                w, m = next(iter(bad.items()))
                raise ConfbenchError(f"Dask worker {w} cannot read {m[0]} ({len(m)} path(s) missing there); "
                                     f"dataset and prediction folders must be on a filesystem every worker sees")

    def _collect(self, futures, tasks) -> Iterator[Tuple[Any, Any]]:
        from distributed import as_completed

        index = {f.key: t for f, t in zip(futures, tasks)}
        for fut in as_completed(futures):
            task = index[fut.key]
            try:
                res = fut.result()
            except Exception as exc:  # the task kept failing (e.g. its worker died every time)
                self.failures.append((getattr(task, "key", str(task)), f"{type(exc).__name__}: {exc}"))
                continue
            yield task, res


#: seconds the interrupt path gives each step (closing the client, the cluster, the workers)
STOP_GRACE = 3.0


def _stop_now(client, cluster, futures, grace: float = STOP_GRACE) -> None:
    """Stop at once, after Ctrl-C or an error: the local cluster's worker processes are told not to
    restart and terminated (running tasks are abandoned; finished ones were already written by the
    driver), outstanding futures are cancelled, and the client and cluster are closed, each step
    bounded by ``grace`` seconds so that nothing waits for a running task. A second Ctrl-C during
    these few seconds is ignored. On an external scheduler only this run's futures are cancelled."""
    import threading

    from .interrupt import sigint_ignored

    with sigint_ignored():
        pids = _local_worker_pids(cluster)
        _terminate(pids, grace)

        def close():
            for step in (lambda: client.cancel(futures, force=True), lambda: client.close(timeout=grace),
                         lambda: cluster.close(timeout=grace)):
                try:
                    step()
                except Exception:  # best effort: the workers are gone already
                    pass

        t = threading.Thread(target=close, name="confbench-dask-stop", daemon=True)
        t.start()
        t.join(3 * grace + 1)
        _terminate(_local_worker_pids(cluster) - pids, grace)  # any a nanny started meanwhile


def _local_worker_pids(cluster) -> set:
    """The worker process ids of a LocalCluster (its nannies live in this process); told not to
    restart a worker that goes away."""
    pids = set()
    for nanny in list(getattr(cluster, "workers", {}).values()) if cluster is not None else []:
        try:
            nanny.close_gracefully(reason="confbench-interrupted")
        except Exception:
            pass
        pid = getattr(nanny, "pid", None)
        if pid:
            pids.add(pid)
    return pids


def _terminate(pids, grace: float) -> None:
    """SIGTERM, then SIGKILL whatever is still alive after ``grace`` seconds."""
    import signal
    import time

    def alive(pid):
        try:
            os.kill(pid, 0)
        except (ProcessLookupError, PermissionError):
            return False
        try:  # a zombie (exited, not yet reaped by its nanny) counts as gone
            with open(f"/proc/{pid}/stat") as fh:
                return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
        except OSError:
            return True

    for sig in (signal.SIGTERM, signal.SIGKILL):
        left = [p for p in pids if alive(p)]
        for p in left:
            try:
                os.kill(p, sig)
            except ProcessLookupError:
                pass
        for _ in range(int(grace / 0.05)):
            if not any(alive(p) for p in left):
                return
            time.sleep(0.05)


def _task_paths(tasks) -> set:
    """Folders the workers must be able to read (dataset frames' parent folders, input roots)."""
    out = set()
    for t in tasks:
        fr = getattr(t, "frame", None)
        if fr is not None and getattr(fr, "left_path", None):
            out.add(str(os.path.dirname(str(fr.left_path))))
        spec = getattr(t, "input_spec", {}) or {}
        if spec.get("root"):
            out.add(str(spec["root"]))
    return out
