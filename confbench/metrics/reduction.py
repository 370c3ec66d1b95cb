"""Pooled curves as a reduction over frames: each pass of the exact selection
(:mod:`confbench.metrics.selection`) is a function of one partition's chunks whose results add up,
so the same code pools serially (one partition, pixel order: bit for bit the sorted curve) or as a
cluster job (:mod:`confbench.results.dask_pool`: one partition per group of frames, partial
results merged as they arrive, one frame in memory per worker).

A *frame part* is ``(err, conf, gt, table)`` of one frame (:class:`confbench.results.store.Part`
without its id); a *chunk* is ``(order keys f32 (m,), values (C, m), weights (m,) or None)``.
"""
from __future__ import annotations

from functools import partial
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np

from .criteria import criteria, criterion_values
from .disparity import d1_indicator


def value_rows(protocol, err, gt, with_d1: bool) -> np.ndarray:
    """The rows pooled for a method: the protocol's criteria, then the D1 row with ``with_d1``."""

    rows = [criterion_values(err, k, gt) for k in criteria(protocol)]
    if with_d1:
        rows.append(d1_indicator(err, gt).astype(np.float32))
    return np.stack(rows)


def method_chunks(protocol, with_d1: bool, parts: Iterable) -> Iterator[tuple]:
    """Chunks ordered by the method's confidence: a tie table's rows as weighted items, else pixels."""
    for p in parts:
        table = p[3]
        if table is not None:
            if table.sums.shape[0] != len(_rows_of(protocol)) + int(with_d1):
                raise AssertionError("internal error: a tie table's rows do not match the protocol")
            yield table.values, table.sums, table.counts
        else:
            yield p[1], value_rows(protocol, p[0], p[2], with_d1), None


def method_keys(parts: Iterable) -> Iterator[tuple]:
    """:func:`method_chunks` without the value rows (``None``): what the histogram passes read, so
    a store reader need not decode a frame's errors for them."""
    for p in parts:
        table = p[3]
        if table is not None:
            yield table.values, None, table.counts
        else:
            yield p[1], None, None


def optimal_chunks(protocol, i: int, parts: Iterable) -> Iterator[tuple]:
    """Chunks of the optimum of criterion ``i`` (``-1``: SEDNet's D1 row): ascending true value."""

    for p in parts:
        e, g = p[0], p[2]
        v = d1_indicator(e, g).astype(np.float32) if i == -1 else criterion_values(e, criteria(protocol)[i], g)
        yield -v, v[None, :], None                  # negation is exact


def _rows_of(protocol):
    from .criteria import criteria

    return criteria(protocol)


def _add(a, b):
    if isinstance(a, dict):
        return {k: a[k] + b[k] for k in a}
    return a + b


class Reduction:
    """Partitions of frames and the chunks a pass reads from them.

    ``frames(partition)`` yields frame parts (picklable for a cluster: a module-level function or
    a :func:`functools.partial` of one); ``transform(parts)`` turns them into chunks. ``total(fn,
    *args)`` sums ``fn(chunks of partition, *args)`` over the partitions (in order, here);
    ``chunks()`` yields every chunk in partition order (for the order-dependent tie rules)."""

    def __init__(self, frames: Callable[[Any], Iterable], partitions: Sequence, transform: Callable = None,
                 method_frames: Callable[[Any], Iterable] = None):
        self.frames = frames
        self.partitions = list(partitions)
        self.transform = transform
        #: the frames for the method's passes, where a reader can skip what those do not use
        #: (a frame's errors, where the method's payload is a tie table)
        self.method_frames = method_frames
        #: the transform for passes marked ``keys_only`` (order keys and weights, no values)
        self.keys_transform = None

    def with_transform(self, transform: Callable) -> "Reduction":
        new = type(self).__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.transform = transform
        return new

    def for_method(self, protocol, with_d1: bool) -> "Reduction":
        r = self.with_transform(partial(method_chunks, protocol, with_d1))
        r.frames = self.method_frames or self.frames
        r.keys_transform = method_keys
        return r

    def for_optimum(self, protocol, i: int) -> "Reduction":
        r = self.with_transform(partial(optimal_chunks, protocol, i))
        r.keys_transform = None
        return r

    def transform_for(self, fn: Callable) -> Callable:
        """The transform a pass reads through: keys only for passes that need no values."""
        return self.keys_transform if getattr(fn, "keys_only", False) and self.keys_transform else self.transform

    def parts(self) -> Iterator:
        for p in self.partitions:
            yield from self.frames(p)

    def chunks(self) -> Iterator[tuple]:
        for p in self.partitions:
            yield from self.transform(self.frames(p))

    def total(self, fn: Callable, *args):
        acc = None
        t = self.transform_for(fn)
        for p in self.partitions:
            r = fn(t(self.frames(p)), *args)
            acc = r if acc is None else _add(acc, r)
        return acc

    def map(self, fn: Callable, *args) -> list:
        """``[fn(chunks of partition, *args)]`` per partition, in partition order (not summed)."""
        return [fn(self.transform(self.frames(p)), *args) for p in self.partitions]

    def totals(self, fn: Callable, *args):
        """``fn(frame parts of partition, *args)`` summed over the partitions (no transform)."""
        acc = None
        for p in self.partitions:
            r = fn(self.frames(p), *args)
            acc = r if acc is None else _add(acc, r)
        return acc
