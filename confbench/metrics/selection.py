"""Streaming exact selection for pooled curves: the prefix sums of the pixels with the highest
confidences, at every density cut, from chunks that are read twice (a 16-bit radix histogram of
order-preserving float32 keys, then the blocks around each cut), never all pixels in memory.

Equal to sorting every pixel (:func:`confbench.metrics.roc.roc_curve`) bit for bit, ties included.
"""
from __future__ import annotations

from typing import Callable, Iterator, Optional, Tuple

import numpy as np
from numba import njit

from .roc import _finish, _takes, _TieSums

def _f32_keys(c: np.ndarray) -> np.ndarray:
    """Order-preserving uint32 keys of float32 values (no NaN; -0.0 must be +0.0)."""
    b = c.view(np.uint32)
    return np.where(b >> np.uint32(31), ~b, b | np.uint32(0x80000000))


def _keys_to_f32(k: np.ndarray) -> np.ndarray:
    k = np.asarray(k, dtype=np.uint32)
    b = np.where(k >> np.uint32(31), k & np.uint32(0x7FFFFFFF), ~k)
    return b.astype(np.uint32).view(np.float32)


@njit(cache=True, nogil=True)
def _hist_hi(bits, hist):
    """Add the histogram of the high 16 bits of the order keys of float32 ``bits`` (uint32 view)."""
    for j in range(bits.shape[0]):
        b = bits[j]
        key = ~b if (b >> 31) else (b | np.uint32(0x80000000))
        hist[key >> 16] += 1


@njit(cache=True, nogil=True)
def _hist_lo(bits, lut, hist_lo):
    """Add, for keys whose high half maps to a slot in ``lut``, the histogram of their low 16 bits."""
    for j in range(bits.shape[0]):
        b = bits[j]
        key = ~b if (b >> 31) else (b | np.uint32(0x80000000))
        s = lut[key >> 16]
        if s >= 0:
            hist_lo[s, key & 0xFFFF] += 1


def _rank_in_hist(hist: np.ndarray, ranks: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """For ranks r >= 1 counted from the TOP bin: the bin holding each and #(items above it)."""
    from_top = np.cumsum(hist[::-1])
    j = np.searchsorted(from_top, ranks, side="left")
    b = hist.size - 1 - j
    above = from_top[j] - hist[b]
    return b, above


def _stream_prefix_sums(chunks: Callable[[], Iterator[Tuple[np.ndarray, np.ndarray]]],
                        n: int, ks: np.ndarray, ties: str, info: Optional[dict] = None) -> np.ndarray:
    """``prefix_sums`` over the concatenation of ``chunks()`` (each (conf f32 (m,), vals (C, m))).

    ``info`` (a dict) receives ``pos_k``, ``c_gt``, ``c_eq``: the positive prefix lengths, and for
    each the numbers of pixels above / tied with its threshold."""
    if ties == "numpy-argsort":
        cs, vs = zip(*chunks())
        from .roc import prefix_sums
        return prefix_sums(np.concatenate(vs, axis=1), np.concatenate(cs), ks, ties)
    ks = np.asarray(ks, dtype=np.int64)
    nch = None
    pos_k = np.unique(ks[ks > 0])
    # pass 1: histogram of the high 16 bits of the keys
    hist_hi = np.zeros(65536, dtype=np.int64)
    for c, v in chunks():
        nch = v.shape[0]
        _hist_hi(np.ascontiguousarray(c).view(np.uint32), hist_hi)
    out = np.zeros((nch, ks.size), dtype=np.float64)
    if pos_k.size == 0:
        return out
    if int(hist_hi.sum()) != n:
        raise AssertionError("internal error: chunk sizes changed between passes")
    b_hi, above_hi = _rank_in_hist(hist_hi, pos_k)
    bins = np.unique(b_hi)
    lut = np.full(65536, -1, dtype=np.int64)
    lut[bins] = np.arange(bins.size)
    # pass 2: low 16 bits inside the bins that hold a threshold
    hist_lo = np.zeros((bins.size, 65536), dtype=np.int64)
    for c, _ in chunks():
        _hist_lo(np.ascontiguousarray(c).view(np.uint32), lut, hist_lo)
    keys = np.zeros(pos_k.size, dtype=np.uint32)
    c_gt = np.zeros(pos_k.size, dtype=np.int64)
    c_eq = np.zeros(pos_k.size, dtype=np.int64)
    for s, bin_ in enumerate(bins):
        sel = np.flatnonzero(b_hi == bin_)
        lo, above_lo = _rank_in_hist(hist_lo[s], pos_k[sel] - above_hi[sel])
        keys[sel] = (np.uint32(bin_) << np.uint32(16)) | lo.astype(np.uint32)
        c_gt[sel] = above_hi[sel] + above_lo
        c_eq[sel] = hist_lo[s][lo]
    if info is not None:
        info.update(pos_k=pos_k, c_gt=c_gt, c_eq=c_eq)
    thr = _keys_to_f32(keys).astype(np.float64)
    u = np.unique(thr)
    ti = np.searchsorted(u, thr)
    # pass 3: bucket sums in pixel order
    ts = _TieSums(u, nch, _takes(pos_k, ti, c_gt, u.size) if ties == "sort" else None)
    for c, v in chunks():
        ts.add(c, v)
    vals = _finish(pos_k, ti, c_gt, c_eq, ts, ties)
    out[:, ks > 0] = vals[:, np.searchsorted(pos_k, ks[ks > 0])]
    return out
