"""Pooling as a Dask job: the passes of the exact pooled selection run on the workers over groups
of stored frames, and their partial results (histograms, bucket sums) are added up at the driver
as they arrive (optional extra ``[distributed]``).

The code is the serial code (:mod:`confbench.metrics.reduction`): a worker calls the same pass
function on the chunks of its partition, reading the payloads from the results folder by path
(the folder must be on a filesystem every worker sees, as the dataset already must). Memory per
worker: one frame's payload plus the pass's accumulator; at the driver: one partial result at a
time plus the running sum. Floating-point sums are added in another order than in the serial
pass, so pooled numbers agree with a serial summarize to ~1e-15 relative, not bit for bit.

Tie rules that follow the order of tied pixels (``ties = "sort"``) and ``numpy-argsort`` read
the frames in order at the driver, as serially.
"""
from __future__ import annotations

from typing import Any, Callable, List, Optional, Sequence

from ..errors import ConfigError
from ..metrics.reduction import Reduction, _add


def _run_pass(fn: Callable, frames: Callable, partition, transform: Optional[Callable], args: tuple):
    parts = frames(partition)
    return fn(transform(parts) if transform is not None else parts, *args)


class DaskReduction(Reduction):
    """A :class:`~confbench.metrics.reduction.Reduction` whose sums run on a Dask cluster."""

    def __init__(self, client, frames: Callable, partitions: Sequence, transform: Callable = None,
                 method_frames: Callable = None):
        super().__init__(frames, partitions, transform, method_frames)
        self.client = client

    def _submit(self, fn: Callable, transform, args: tuple) -> list:
        return [self.client.submit(_run_pass, fn, self.frames, p, transform, args, pure=False)
                for p in self.partitions]

    def _sum(self, fn: Callable, transform, args: tuple):
        from distributed import as_completed

        futures = self._submit(fn, transform, args)
        acc = None
        try:
            for fut in as_completed(futures):
                r = fut.result()
                acc = r if acc is None else _add(acc, r)
                fut.release()
        except BaseException:
            for f in futures:
                f.cancel()
            raise
        return acc

    def total(self, fn: Callable, *args):
        return self._sum(fn, self.transform_for(fn), args)

    def totals(self, fn: Callable, *args):
        return self._sum(fn, None, args)

    def map(self, fn: Callable, *args) -> list:
        futures = self._submit(fn, self.transform, args)
        try:
            return self.client.gather(futures)
        except BaseException:
            for f in futures:
                f.cancel()
            raise


class DaskPool:
    """A Dask client for summarize: ``DaskPool(scheduler="tcp://HOST:8786")`` joins a running
    cluster, ``DaskPool(workers=N)`` starts a local one on 127.0.0.1 (closed by :meth:`close`).
    ``frames_per_partition``: stored frames one worker reads per pass call."""

    def __init__(self, workers: Optional[int] = None, scheduler: Optional[str] = None,
                 frames_per_partition: int = 32, client=None):
        try:
            from distributed import Client, LocalCluster
        except ModuleNotFoundError as exc:
            raise ConfigError("pooling on a cluster needs the [distributed] extra: "
                              "pip install 'confbench[distributed]'") from exc
        if frames_per_partition < 1:
            raise ConfigError(f"frames_per_partition must be >= 1 (got {frames_per_partition})")
        self.frames_per_partition = int(frames_per_partition)
        self._cluster = None
        self._own = client is None
        if client is not None:
            self.client = client
        elif scheduler:
            try:
                self.client = Client(scheduler, timeout="20s")
            except OSError as exc:
                raise ConfigError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        else:
            self._cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True,
                                         host="127.0.0.1", dashboard_address=None, silence_logs=40)
            self.client = Client(self._cluster)

    def reduction(self, frames: Callable, entries: List[Any], method_frames: Callable = None) -> DaskReduction:
        k = self.frames_per_partition
        parts = [entries[i:i + k] for i in range(0, len(entries), k)] or [[]]
        return DaskReduction(self.client, frames, parts, method_frames=method_frames)

    def describe(self) -> dict:
        return {"type": "dask", "frames_per_partition": self.frames_per_partition,
                "workers": len(self.client.scheduler_info().get("workers", {}))}

    def close(self) -> None:
        if self._own:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
