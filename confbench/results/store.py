"""Task payloads: what a results folder keeps of each task besides its json records, sized by
what the run's protocol needs to aggregate exactly.

Store modes (``[store] mode``, part of every result's key):

``"exact"`` (default), by protocol:
  * per-image protocols (``poggi``, ``laf``, any ``pooling = "per-image"``): no payload at all;
    aggregation averages the per-frame rows and curves of the json records;
  * pooled protocols with ``ties = "exact"`` (``default``, ``sednet``): the frame keeps its
    evaluated errors (and GT where a D1 figure needs it); each method keeps the smaller of

    - a *tie table*: its distinct confidences, the number of evaluated pixels at each and, per
      value row of the protocol (criteria, then SEDNet's D1 row), the float64 sum of the values
      over those pixels. Under exact ties a pooled curve depends on nothing else, so it is exact
      (the sums differ from a pixel-order sum only in float64 rounding, ~1e-16 relative);
    - its confidences at the evaluated pixels (pixel order, as the frame's errors);
  * pooled protocols whose number depends on the order of tied pixels (``ties = "sort"`` /
    ``"numpy-argsort"``) or on per-pixel pairs (``uncertainty_stats``): the confidences.

``"pixels"``: every method's confidences and the frame's errors and GT at every evaluated pixel,
whatever the protocol (the layout of confbench < 0.4, for analyses of one's own).

Every array is compressed losslessly with zlib, on its raw bytes or byte-shuffled (float32 bytes
grouped by significance), whichever a sample of it compresses better, or stored raw when neither
gains. Bytes per pixel: :func:`payload_bytes`.
"""
from __future__ import annotations

import json
import sys
import zlib
from typing import Dict, NamedTuple, Optional

import numpy as np

from ..errors import ConfigError

STORE_MODES = ("exact", "pixels")
DEFAULT_STORE = "exact"
_HEADER = "__payload__"
_SAMPLE = 65536


class Table(NamedTuple):
    """A method's tie table on one frame: ``values`` (float32, distinct oriented confidences,
    ascending), ``counts`` (int64, evaluated pixels at each), ``sums`` (float64, (R, len(values)):
    per value row, the sum of the row's values over those pixels)."""

    values: np.ndarray
    counts: np.ndarray
    sums: np.ndarray


class Part(NamedTuple):
    """One frame of one (dataset, input, method) as the store gives it back: ``err`` (px, float32)
    and ``gt`` (px, or None where not stored) at the evaluated pixels, and the method's ``conf``
    (pixel order) or ``table``; both None for the optimum."""

    frame: str
    err: Optional[np.ndarray]
    gt: Optional[np.ndarray]
    conf: Optional[np.ndarray] = None
    table: Optional[Table] = None


def check_mode(mode: str, where: str = "[store] mode") -> str:
    if mode not in STORE_MODES:
        raise ConfigError(f"{where}: unknown store mode '{mode}' (expected one of {', '.join(STORE_MODES)})")
    return mode


def keeps_pixels(protocol, mode: str = DEFAULT_STORE) -> bool:
    """Whether the frame's errors are stored (anything pooled, or the pixels mode)."""
    return mode == "pixels" or protocol.pooling == "pooled"


def table_allowed(protocol, mode: str = DEFAULT_STORE) -> bool:
    """Whether a tie table reproduces this protocol's pooled numbers exactly."""
    return (mode == "exact" and protocol.pooling == "pooled" and protocol.ties == "exact"
            and not protocol.uncertainty_stats)


def needs_gt(protocol, mode: str = DEFAULT_STORE) -> bool:
    from ..metrics.criteria import criteria

    return mode == "pixels" or bool(protocol.d1_auc) or any(k.kind == "d1" for k in criteria(protocol))


def table_rows(protocol, err: np.ndarray, gt: Optional[np.ndarray]) -> np.ndarray:
    """The value rows a tie table sums, (R, n): the protocol's criteria, then SEDNet's D1 indicator
    when ``d1_auc`` (what :class:`~confbench.metrics.pooling.CurveAccumulator` pools)."""
    from ..metrics.reduction import value_rows

    return value_rows(protocol, err, gt, bool(protocol.d1_auc and gt is not None))


def tie_table(conf: np.ndarray, rows: np.ndarray, values: Optional[np.ndarray] = None) -> Table:
    """The tie table of prepared (oriented float32) confidences and their value rows (``values``:
    ``np.unique(conf)`` when already computed)."""
    values = np.unique(conf) if values is None else values
    inv = np.searchsorted(values, conf)
    counts = np.bincount(inv, minlength=values.size)
    sums = np.stack([np.bincount(inv, weights=r.astype(np.float64), minlength=values.size) for r in rows])
    return Table(values.astype(np.float32), counts.astype(np.int64), sums)


# ----------------------------------------------------------------------------- codec


_UINT = {2: np.uint16, 4: np.uint32, 8: np.uint64}


def _shuffle(raw: np.ndarray) -> bytes:
    """The bytes of ``raw`` grouped by significance: all first (least significant) bytes, then
    all second bytes, ... (little-endian, as numpy stores them here)."""
    it = raw.dtype.itemsize
    if it not in _UINT or sys.byteorder != "little":
        return np.ascontiguousarray(raw.view(np.uint8).reshape(-1, it).T).tobytes()
    u = raw.view(_UINT[it])
    return b"".join((u >> np.array(8 * k, dtype=u.dtype)).astype(np.uint8).tobytes() for k in range(it))


def _unshuffle(data: bytes, dtype, n: int) -> np.ndarray:
    it = np.dtype(dtype).itemsize
    planes = np.frombuffer(data, np.uint8).reshape(it, n)
    if it not in _UINT or sys.byteorder != "little":
        return np.ascontiguousarray(planes.T).view(dtype).reshape(n)
    t = _UINT[it]
    u = planes[0].astype(t)
    for k in range(1, it):
        u |= planes[k].astype(t) << np.array(8 * k, dtype=t)
    return u.view(dtype)


def _choose_codec(a: np.ndarray) -> tuple:
    """(codec, zlib level) from a sample: the better of raw / shuffled bytes, or none."""
    s = a[:_SAMPLE]
    raw = s.tobytes()
    if not raw:
        return "raw", 0
    lr = len(zlib.compress(raw, 1))
    ls = len(zlib.compress(_shuffle(s), 1)) if a.dtype.itemsize > 1 else lr + 1
    best = min(lr, ls)
    if best > 0.95 * len(raw):
        return "raw", 0
    level = 6 if best < 0.5 * len(raw) else 1     # well-compressible data is also fast at level 6
    return ("zlib" if lr <= ls else "zlib-shuffle"), level


def encode(arrays: Dict[str, np.ndarray], kind: str) -> Dict[str, np.ndarray]:
    """npz entries of a payload: one uint8 blob per array and a json header (kind, codecs)."""
    head = {"kind": kind, "arrays": {}}
    out = {}
    for name, a in arrays.items():
        a = np.ascontiguousarray(a)
        flat = a.reshape(-1)
        codec, level = _choose_codec(flat)
        if codec == "raw":
            data = flat.tobytes()
        elif codec == "zlib":
            data = zlib.compress(flat.tobytes(), level)
        else:
            data = zlib.compress(_shuffle(flat), level)
        head["arrays"][name] = {"dtype": a.dtype.str, "shape": list(a.shape), "codec": codec}
        out[name] = np.frombuffer(data, dtype=np.uint8)
    out[_HEADER] = np.frombuffer(json.dumps(head).encode(), dtype=np.uint8)
    return out


def decode(z) -> tuple:
    """(kind, {name: array}) of a loaded payload npz."""
    head = json.loads(bytes(z[_HEADER]).decode())
    arrays = {}
    for name, h in head["arrays"].items():
        data = z[name].tobytes()
        n = int(np.prod(h["shape"])) if h["shape"] else 1
        if h["codec"] == "raw":
            a = np.frombuffer(data, dtype=h["dtype"]).copy()
        elif h["codec"] == "zlib":
            a = np.frombuffer(zlib.decompress(data), dtype=h["dtype"]).copy()
        else:
            a = _unshuffle(zlib.decompress(data), h["dtype"], n)
        arrays[name] = a.reshape(h["shape"])
    return head["kind"], arrays


def encoded_size(entries: Dict[str, np.ndarray]) -> int:
    return sum(v.nbytes for v in entries.values())


# ----------------------------------------------------------------------------- payloads


def frame_payload(err: np.ndarray, gt: np.ndarray, protocol, mode: str) -> Optional[Dict[str, np.ndarray]]:
    """npz entries of a frame's payload, or None when the protocol aggregates without pixels."""
    if not keeps_pixels(protocol, mode):
        return None
    arrays = {"err": err}
    if needs_gt(protocol, mode):
        arrays["gt"] = np.asarray(gt, dtype=np.float32)
    return encode(arrays, "frame")


def method_payload(conf: np.ndarray, err: np.ndarray, gt: Optional[np.ndarray], protocol,
                   mode: str) -> Optional[Dict[str, np.ndarray]]:
    """npz entries of one method's payload on a frame (``conf`` prepared, at the evaluated pixels),
    the smaller exact one the protocol allows; None when it needs none."""
    if not keeps_pixels(protocol, mode):
        return None
    pixels = encode({"conf": conf}, "pixels")
    if not table_allowed(protocol, mode) or conf.size == 0:
        return pixels
    values = np.unique(conf)
    rows = 1 + len(table_rows_spec(protocol))
    if values.size * (4 + 8 * rows) > 4 * conf.size:      # a table cannot win even uncompressed
        return pixels
    t = tie_table(conf, table_rows(protocol, err, gt), values)
    table = encode({"values": t.values, "counts": t.counts, "sums": t.sums}, "table")
    return table if encoded_size(table) < encoded_size(pixels) else pixels


def table_rows_spec(protocol) -> list:
    """The names of a tie table's value rows (criteria, then ``d1`` for ``d1_auc``)."""
    from ..metrics.criteria import criteria

    return [k.name for k in criteria(protocol)] + (["d1"] if protocol.d1_auc else [])
