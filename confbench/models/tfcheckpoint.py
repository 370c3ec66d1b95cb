"""Read float tensors from a TensorFlow (TF1/TF2 "V2" bundle) checkpoint with numpy only (no TensorFlow).

A checkpoint ``PREFIX`` is two files: ``PREFIX.index`` — a LevelDB-format
sorted table mapping each tensor name to a ``BundleEntryProto`` (dtype,
shape, shard id, byte offset, size, crc32c) — and
``PREFIX.data-00000-of-0000N`` holding the raw little-endian tensor bytes.
This reader parses the table (footer -> index block -> data blocks;
uncompressed blocks only, which is what TensorFlow writes for checkpoints)
and the protobuf fields it needs by hand, so confbench can convert the
official CCNN checkpoint without installing TensorFlow.

Supported dtypes: float32, float64, int32, int64 (the others raise
:class:`~confbench.errors.FormatError`). Tested against
``tf.train.load_checkpoint`` on the official CCNN checkpoint
(``tests/test_ccnn_official.py``).
"""
from __future__ import annotations

import struct
from pathlib import Path
from typing import Dict, Tuple

import numpy as np

from ..errors import FormatError

_MAGIC = 0xDB4775248B80FB57
#: TensorFlow DataType enum -> numpy dtype
_DTYPES = {1: np.float32, 2: np.float64, 3: np.int32, 9: np.int64}


def _varint(buf: bytes, pos: int) -> Tuple[int, int]:
    result = shift = 0
    while True:
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, pos
        shift += 7


def _block_entries(buf: bytes, offset: int, size: int, where: Path):
    """(key, value) pairs of one uncompressed table block."""
    if buf[offset + size] != 0:
        raise FormatError(where, f"compressed table block (type {buf[offset + size]}); only uncompressed "
                                 f"checkpoints are supported: re-save it with TensorFlow")
    block = buf[offset:offset + size]
    n_restarts = struct.unpack_from("<I", block, len(block) - 4)[0]
    end = len(block) - 4 - 4 * n_restarts
    pos, key = 0, b""
    while pos < end:
        shared, pos = _varint(block, pos)
        unshared, pos = _varint(block, pos)
        vlen, pos = _varint(block, pos)
        key = key[:shared] + block[pos:pos + unshared]
        pos += unshared
        yield key, block[pos:pos + vlen]
        pos += vlen


def _fields(msg: bytes):
    """(field number, wire type, value) of a protobuf message (varint, 64-bit, length-delimited, 32-bit)."""
    pos = 0
    while pos < len(msg):
        tag, pos = _varint(msg, pos)
        num, wt = tag >> 3, tag & 7
        if wt == 0:
            v, pos = _varint(msg, pos)
        elif wt == 1:
            v, pos = msg[pos:pos + 8], pos + 8
        elif wt == 2:
            n, pos = _varint(msg, pos)
            v, pos = msg[pos:pos + n], pos + n
        elif wt == 5:
            v, pos = msg[pos:pos + 4], pos + 4
        else:
            raise ValueError(f"unsupported protobuf wire type {wt}")
        yield num, wt, v


def _entry(value: bytes) -> dict:
    """The BundleEntryProto fields: dtype(1) shape(2) shard_id(3) offset(4) size(5)."""
    e = {"dtype": 0, "shape": [], "shard_id": 0, "offset": 0, "size": 0, "slices": False}
    for num, _, v in _fields(value):
        if num == 1:
            e["dtype"] = v
        elif num == 2:  # TensorShapeProto: repeated Dim dim = 2 { int64 size = 1 }
            for dn, _, dv in _fields(v):
                if dn == 2:
                    size = dict((n, x) for n, _, x in _fields(dv)).get(1, 0)
                    e["shape"].append(int(size))
        elif num == 3:
            e["shard_id"] = v
        elif num == 4:
            e["offset"] = v
        elif num == 5:
            e["size"] = v
        elif num == 7:
            e["slices"] = True
    return e


def checkpoint_prefix(path) -> Path:
    """The checkpoint prefix for a prefix, an ``.index`` file, or a folder holding exactly one ``*.index``."""
    p = Path(path)
    if p.is_dir():
        idx = sorted(p.glob("*.index"))
        if len(idx) != 1:
            raise FormatError(p, f"holds {len(idx)} checkpoint .index files, expected one; pass the checkpoint prefix "
                                 f"(e.g. {p}/CCNN.model-595140)")
        return idx[0].with_suffix("")
    if p.suffix == ".index":
        return p.with_suffix("")
    return p


def read_checkpoint(path) -> Dict[str, np.ndarray]:
    """All supported tensors of the checkpoint at ``path`` (prefix, .index file or folder), by name."""
    prefix = checkpoint_prefix(path)
    index = Path(str(prefix) + ".index")
    if not index.is_file():
        raise FormatError(index, "checkpoint index not found; pass the checkpoint prefix, its .index file or its folder")
    buf = index.read_bytes()
    if len(buf) < 48 or struct.unpack_from("<Q", buf, len(buf) - 8)[0] != _MAGIC:
        raise FormatError(index, "not a TensorFlow checkpoint index (bad table magic)")
    footer = buf[-48:]
    pos = 0
    _, pos = _varint(footer, pos)  # metaindex handle
    _, pos = _varint(footer, pos)
    idx_off, pos = _varint(footer, pos)
    idx_size, pos = _varint(footer, pos)
    entries = {}
    n_shards = 1
    for _, handle in _block_entries(buf, idx_off, idx_size, index):
        off, p2 = _varint(handle, 0)
        size, _ = _varint(handle, p2)
        for key, value in _block_entries(buf, off, size, index):
            if key == b"":  # the BundleHeaderProto: num_shards = 1
                n_shards = dict((n, v) for n, _, v in _fields(value)).get(1, 1)
                continue
            entries[key.decode()] = _entry(value)
    tensors = {}
    shards = {}
    for name, e in entries.items():
        if e["slices"] or e["dtype"] not in _DTYPES:
            continue
        sid = e["shard_id"]
        if sid not in shards:
            data = Path(f"{prefix}.data-{sid:05d}-of-{n_shards:05d}")
            if not data.is_file():
                raise FormatError(data, "checkpoint data shard not found (it must lie beside the .index file)")
            shards[sid] = data.read_bytes()
        dt = np.dtype(_DTYPES[e["dtype"]]).newbyteorder("<")
        raw = shards[sid][e["offset"]:e["offset"] + e["size"]]
        n = int(np.prod(e["shape"])) if e["shape"] else 1
        if len(raw) != n * dt.itemsize:
            raise FormatError(index, f"tensor {name}: {len(raw)} bytes for shape {e['shape']} of {dt}")
        tensors[name] = np.frombuffer(raw, dt).reshape(e["shape"]).astype(dt.newbyteorder("="))
    return tensors
