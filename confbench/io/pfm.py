"""PFM (portable float map) reader and writer.

Format: ASCII header ``Pf`` (1 channel) or ``PF`` (3 channels), width and
height, and a scale whose sign gives the byte order (negative = little
endian, positive = big endian); then ``W*H*C`` float32 values with rows stored
**bottom to top**. The reader accepts ``#`` comment lines and any whitespace
between header tokens, and returns rows top to bottom.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import FormatError
from .files import atomic_write_bytes, read_bytes

_WS = b" \t\r\n\v\f"
_MAX_HEADER = 1 << 16


def _tokens(buf: bytes, path, count: int):
    """The first ``count`` header tokens and the offset just after the last one."""
    toks, i, n = [], 0, min(len(buf), _MAX_HEADER)
    while len(toks) < count:
        while i < n and buf[i] in _WS:
            i += 1
        if i < n and buf[i] == ord("#"):
            while i < n and buf[i] not in b"\r\n":
                i += 1
            continue
        if i >= n:
            raise FormatError(path, f"bad PFM header: expected 'Pf'/'PF', width, height and scale, "
                                    f"found only {len(toks)} header token(s)")
        j = i
        while j < n and buf[j] not in _WS and buf[j] != ord("#"):
            j += 1
        toks.append(buf[i:j])
        i = j
    return toks, i


def read_pfm(path) -> np.ndarray:
    """Read a PFM file as float32, shape (H, W) for ``Pf`` or (H, W, 3) for ``PF``, rows top to bottom.

    Values are returned as stored (no invalid-value handling; MiddEval3 uses
    +inf for unknown). Bad header, bad dimensions, wrong data size
    (truncated, or sized for another channel count) raise FormatError.
    """
    buf = read_bytes(path)
    if not buf.startswith((b"Pf", b"PF")):
        raise FormatError(path, f"bad PFM header: starts with {buf[:2]!r}, expected 'Pf' (1 channel) or 'PF' (3 channels)")
    toks, end = _tokens(buf, path, 4)
    magic = toks[0]
    if magic not in (b"Pf", b"PF"):
        raise FormatError(path, f"bad PFM header: magic {magic[:10]!r}, expected 'Pf' or 'PF'")
    chans = 1 if magic == b"Pf" else 3
    try:
        w, h = int(toks[1]), int(toks[2])
    except ValueError:
        raise FormatError(path, f"bad PFM dimensions {toks[1][:20]!r} x {toks[2][:20]!r}: expected two positive integers") from None
    if w <= 0 or h <= 0 or w > 1 << 20 or h > 1 << 20:
        raise FormatError(path, f"bad PFM dimensions {w} x {h}: expected positive integers up to 2^20")
    try:
        scale = float(toks[3])
    except ValueError:
        raise FormatError(path, f"bad PFM scale {toks[3][:20]!r}: expected a non-zero number") from None
    if scale == 0 or not math.isfinite(scale):
        raise FormatError(path, f"bad PFM scale {scale}: expected a finite non-zero number (its sign gives the byte order)")
    # exactly one whitespace byte ends the header; tolerate "\r\n"
    if end >= len(buf) or buf[end] not in _WS:
        raise FormatError(path, "bad PFM header: no whitespace after the scale")
    start = end + 1
    need = w * h * chans * 4
    have = len(buf) - start
    if have == need + 1 and buf[end:end + 2] == b"\r\n":
        start, have = start + 1, have - 1
    if have != need:
        other = 3 if chans == 1 else 1
        hint = ""
        if have == w * h * other * 4:
            hint = f"; the size fits {other} channel(s): wrong channel count in the header ({magic.decode()})"
        what = "truncated" if have < need else "has trailing bytes"
        raise FormatError(path, f"PFM data {what}: {have} bytes for {w}x{h}x{chans} float32, expected {need}{hint}")
    dt = np.dtype("<f4") if scale < 0 else np.dtype(">f4")
    arr = np.frombuffer(buf, dtype=dt, count=w * h * chans, offset=start)
    arr = arr.reshape((h, w, chans) if chans == 3 else (h, w))[::-1]
    return np.ascontiguousarray(arr, dtype=np.float32)


def write_pfm(path, arr) -> None:
    """Write a float array (H, W) or (H, W, 3) as little-endian PFM (scale -1), atomically."""
    a = np.asarray(arr)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 3)) or a.size == 0:
        raise FormatError(path, f"cannot write an array of shape {a.shape} as PFM: expected (H, W) or (H, W, 3)")
    if not np.issubdtype(a.dtype, np.number) or np.iscomplexobj(a):
        raise FormatError(path, f"cannot write dtype {a.dtype} as PFM: expected real numbers")
    h, w = a.shape[:2]
    magic = "PF" if a.ndim == 3 else "Pf"
    header = f"{magic}\n{w} {h}\n-1.0\n".encode("ascii")
    data = np.ascontiguousarray(a[::-1], dtype="<f4").tobytes()
    atomic_write_bytes(path, header + data)
