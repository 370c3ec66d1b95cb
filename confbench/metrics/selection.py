"""Streaming exact selection for pooled curves: the prefix sums of the pixels with the highest
confidences, at every density cut, from chunks that are read twice (a 16-bit radix histogram of
order-preserving float32 keys, then the blocks around each cut), never all pixels in memory.

Equal to sorting every pixel (:func:`confbench.metrics.roc.roc_curve`) bit for bit, ties included.
"""
from __future__ import annotations

from typing import Optional, Tuple

import numpy as np
from numba import njit

from .buckets import _NO_WEIGHTS, _bucket_w, _Buckets
from .roc import _finish, _takes, _TieSums


def _f32_keys(c: np.ndarray) -> np.ndarray:
    """Order-preserving uint32 keys of float32 values (no NaN; -0.0 must be +0.0)."""
    b = c.view(np.uint32)
    return np.where(b >> np.uint32(31), ~b, b | np.uint32(0x80000000))


def _keys_to_f32(k: np.ndarray) -> np.ndarray:
    k = np.asarray(k, dtype=np.uint32)
    b = np.where(k >> np.uint32(31), k & np.uint32(0x7FFFFFFF), ~k)
    return b.astype(np.uint32).view(np.float32)


def _rank_in_hist(hist: np.ndarray, ranks: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """For ranks r >= 1 counted from the TOP bin: the bin holding each and #(items above it)."""
    from_top = np.cumsum(hist[::-1])
    j = np.searchsorted(from_top, ranks, side="left")
    b = hist.size - 1 - j
    above = from_top[j] - hist[b]
    return b, above


@njit(cache=True, nogil=True)
def _hist_hi(bits, w, hist):
    """Add the histogram of the high 16 bits of the order keys of float32 ``bits`` (uint32 view),
    each item counted ``w[j]`` times (``w`` empty: once)."""
    weighted = w.shape[0] > 0
    for j in range(bits.shape[0]):
        b = bits[j]
        key = ~b if (b >> 31) else (b | np.uint32(0x80000000))
        hist[key >> 16] += w[j] if weighted else 1


@njit(cache=True, nogil=True)
def _hist_lo(bits, w, lut, hist_lo):
    """Add, for keys whose high half maps to a slot in ``lut``, the histogram of their low 16 bits
    (weights as in :func:`_hist_hi`)."""
    weighted = w.shape[0] > 0
    for j in range(bits.shape[0]):
        b = bits[j]
        key = ~b if (b >> 31) else (b | np.uint32(0x80000000))
        s = lut[key >> 16]
        if s >= 0:
            hist_lo[s, key & 0xFFFF] += w[j] if weighted else 1




def _bits(c):
    return np.ascontiguousarray(c, dtype=np.float32).view(np.uint32)


def _weights(w):
    return _NO_WEIGHTS if w is None else np.ascontiguousarray(w, dtype=np.int64)


def pass_hist_hi(chunks) -> np.ndarray:
    """Pass 1 over chunks ``(conf f32 (m,), vals (C, m), weights (m,) or None)``: the 65,536-bin
    histogram of the high 16 bits of the order keys (int64 counts; partial results add up)."""
    hist = np.zeros(65536, dtype=np.int64)
    for c, _, w in chunks:
        _hist_hi(_bits(c), _weights(w), hist)
    return hist


def pass_hist_lo(chunks, lut: np.ndarray, nbins: int) -> np.ndarray:
    """Pass 2: histograms of the low 16 bits inside the ``nbins`` high bins that ``lut`` maps."""
    hist_lo = np.zeros((nbins, 65536), dtype=np.int64)
    for c, _, w in chunks:
        _hist_lo(_bits(c), _weights(w), lut, hist_lo)
    return hist_lo


pass_hist_lo.keys_only = True


pass_hist_hi.keys_only = True


def pass_buckets(chunks, u: np.ndarray, nch: int) -> dict:
    """Pass 3 (exact ties): per-bucket counts and sums around the thresholds ``u``."""
    cnt = np.zeros(2 * u.size + 1, dtype=np.int64)
    sums = np.zeros((nch, 2 * u.size + 1), dtype=np.float64)
    for c, v, w in chunks:
        _bucket_w(np.ascontiguousarray(c, dtype=np.float32), np.ascontiguousarray(v), _weights(w), u, cnt, sums)
    return {"cnt": cnt, "sums": sums}


def _thresholds(red, n: int, pos_k: np.ndarray, hist_hi: Optional[np.ndarray] = None):
    """Exact threshold keys at the positive prefix lengths ``pos_k`` and, for each, the pixel
    counts above / tied (two histogram passes of the reduction ``red``; the first is skipped when
    its result ``hist_hi`` is given)."""
    if hist_hi is None:
        hist_hi = red.total(pass_hist_hi)
    if int(hist_hi.sum()) != n:
        raise AssertionError("internal error: chunk sizes changed between passes")
    b_hi, above_hi = _rank_in_hist(hist_hi, pos_k)
    bins = np.unique(b_hi)
    lut = np.full(65536, -1, dtype=np.int64)
    lut[bins] = np.arange(bins.size)
    hist_lo = red.total(pass_hist_lo, lut, int(bins.size))
    keys = np.zeros(pos_k.size, dtype=np.uint32)
    c_gt = np.zeros(pos_k.size, dtype=np.int64)
    c_eq = np.zeros(pos_k.size, dtype=np.int64)
    for s, bin_ in enumerate(bins):
        sel = np.flatnonzero(b_hi == bin_)
        lo, above_lo = _rank_in_hist(hist_lo[s], pos_k[sel] - above_hi[sel])
        keys[sel] = (np.uint32(bin_) << np.uint32(16)) | lo.astype(np.uint32)
        c_gt[sel] = above_hi[sel] + above_lo
        c_eq[sel] = hist_lo[s][lo]
    return keys, c_gt, c_eq


def stream_prefix_sums(red, n: int, nch: int, ks: np.ndarray, ties: str, info: Optional[dict] = None) -> np.ndarray:
    """``prefix_sums`` (C = ``nch`` value rows) over every chunk of the reduction ``red``
    (:class:`confbench.metrics.reduction.Reduction`: chunks ``(conf, vals, weights)`` of n pixels
    in all, weights = pixels per item, None = 1).

    Exact ties need only order-free sums, so every pass is a sum of partial results (serial, or
    a cluster job); "sort" follows the tie blocks in chunk order (one process), "numpy-argsort"
    concatenates every chunk. ``info`` (a dict) receives ``pos_k``, ``c_gt``, ``c_eq``: the
    positive prefix lengths, and for each the numbers of pixels above / tied with its threshold."""
    if ties == "numpy-argsort":
        from .roc import prefix_sums

        items = list(red.chunks())
        if any(w is not None for _, _, w in items):
            raise AssertionError("internal error: weighted chunks under ties='numpy-argsort'")
        return prefix_sums(np.concatenate([v for _, v, _ in items], axis=1),
                           np.concatenate([c for c, _, _ in items]), ks, ties)
    ks = np.asarray(ks, dtype=np.int64)
    pos_k = np.unique(ks[ks > 0])
    out = np.zeros((nch, ks.size), dtype=np.float64)
    if pos_k.size == 0:
        return out
    keys, c_gt, c_eq = _thresholds(red, n, pos_k)
    if info is not None:
        info.update(pos_k=pos_k, c_gt=c_gt, c_eq=c_eq)
    thr = _keys_to_f32(keys).astype(np.float64)
    u = np.unique(thr)
    ti = np.searchsorted(u, thr)
    if ties == "sort":   # pass 3 in pixel order: partial tie blocks depend on it
        ts = _TieSums(u, nch, _takes(pos_k, ti, c_gt, u.size))
        for c, v, w in red.chunks():
            if w is not None:
                raise AssertionError("internal error: weighted chunks under ties='sort'")
            ts.add(c, v)
    else:
        b = red.total(pass_buckets, u, nch)
        ts = _Buckets(b["cnt"], b["sums"])
    vals = _finish(pos_k, ti, c_gt, c_eq, ts, ties)
    out[:, ks > 0] = vals[:, np.searchsorted(pos_k, ks[ks > 0])]
    return out
