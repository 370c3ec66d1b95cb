"""The frames a pooled bootstrap resamples, in bounded memory.

Each bootstrap replicate recomputes a pooled curve over a draw of frames
(:func:`confbench.metrics.stats.bootstrap_pooled`); exactly, that needs every stored pixel (or
tie-table row) of the entry in memory at once, sorted. Up to :data:`EXACT_ITEMS` items it does
so. Above, each frame is reduced to :data:`BINS` quantile bins of the entry's pooled order (the
method's confidence; the optimum's true error; edges from a regular subsample of about a million
items), then per frame and bin the pixel count and the sum of the primary criterion, so a replicate resolves the order to 1/BINS of the pixels and interpolates within a
bin as within a tie block. The entry's point estimate stays the exact pooled AUC of summary.csv;
statistics.json says which entries used binned replicates and the AUC their bins give with every
frame drawn once (``binned_est``), the size of the approximation on that entry.
"""
from __future__ import annotations

from typing import List, Optional, Tuple

import numpy as np

#: items (pixels, or tie-table rows) of an entry up to which replicates use every pixel
EXACT_ITEMS = 1_000_000
#: quantile bins per entry above that
BINS = 1024


def replicate_frames(out, ds: str, inp: str, meth: str, meta: dict, protocol,
                     exact_items: int = EXACT_ITEMS, bins: int = BINS, pool=None) -> Tuple[List[tuple], Optional[str]]:
    """``([(frame_id, frame tuple)], note)``: exact frames ``(err, conf, gt, table)`` when the entry
    is small, else one binned table per frame (note says so; None when exact). ``pool``: a
    :class:`~confbench.results.dask_pool.DaskPool` to bin the frames on."""
    from .folder import entry_frames, load_parts

    entries = entry_frames(out, ds, inp, meth, meta)
    sizes = [_items(out, e) for e in entries]
    if sum(sizes) <= exact_items:
        return [(p.frame, (p.err, p.conf, p.gt, p.table))         # a tie table needs no errors
                for p in load_parts(out, entries, frame_for_tables=False)], None
    return _binned(out, entries, protocol, meth, bins, pool), f"binned replicates: {bins} quantile bins per frame"


def _items(out, entry) -> int:
    """Stored items of one frame of an entry (from the payload headers, nothing decompressed)."""
    import json

    from .folder import task_dir

    _, rel, ffile, mfile = entry
    with np.load(task_dir(out, rel) / (mfile or ffile)) as z:
        head = json.loads(bytes(z["__payload__"]).decode())
    shape = next(iter(head["arrays"].values()))["shape"]
    return int(shape[-1]) if shape else 1


def _sample(chunks, stride: int) -> tuple:
    """A regular subsample of pixel items (weight ``stride`` each) and every tie-table row."""
    vals, wts = [np.zeros(0)], [np.zeros(0)]
    for c, _, w in chunks:
        if w is None:
            vals.append(np.asarray(c[::stride], dtype=np.float64))
            wts.append(np.full(vals[-1].size, float(stride)))
        else:
            vals.append(np.asarray(c, dtype=np.float64))
            wts.append(np.asarray(w, dtype=np.float64))
    return np.concatenate(vals), np.concatenate(wts)


def _edges(red, n_items: int, bins: int, sample: int = 1_000_000) -> np.ndarray:
    """Bin edges of the entry's pooled order: weighted quantiles of a regular subsample of its
    items (every pixel up to ``sample`` items; tie-table rows with their counts, all of them)."""
    parts = red.map(_sample, max(1, n_items // sample))
    v = np.concatenate([p[0] for p in parts])
    w = np.concatenate([p[1] for p in parts])
    order = np.argsort(v, kind="stable")
    v, cw = v[order], np.cumsum(w[order])
    at = np.searchsorted(cw, np.arange(1, bins) * cw[-1] / bins)
    return np.unique(v[np.minimum(at, v.size - 1)])


def _frame_tables(chunks, u: np.ndarray) -> list:
    """One binned table per frame of a partition (chunks: one per frame)."""
    from ..metrics.selection import pass_buckets
    from .store import Table

    out = []
    for chunk in chunks:
        b = pass_buckets([chunk], u, chunk[1].shape[0])
        keep = b["cnt"] > 0
        idx = np.flatnonzero(keep).astype(np.float32)          # bucket order = confidence order
        out.append(Table(idx, b["cnt"][keep], b["sums"][:1, keep]))
    return out


def _binned(out, entries, protocol, meth: str, bins: int, pool=None) -> List[tuple]:
    from .records import OPTIMAL
    from .folder import pooled_reduction

    red = pooled_reduction(out, entries, pool)
    red = red.for_optimum(protocol, 0) if meth == OPTIMAL else red.for_method(protocol, False)
    u = _edges(red, sum(_items(out, e) for e in entries), bins)
    tables = [t for part in red.map(_frame_tables, u) for t in part]
    return [(e[0], (None, None, None, t)) for e, t in zip(entries, tables)]
