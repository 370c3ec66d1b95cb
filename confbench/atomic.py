"""Atomic file writes: write to a temporary file in the same folder, then ``os.replace``.

A run killed at any moment leaves either the old file or the new one, never a
half-written file. The file gets the permissions a plain ``open(path, "w")`` would give
(0666 minus the umask, typically 0644), not the temporary file's private 0600.
"""
from __future__ import annotations

import io
import json
import os
import tempfile
import threading
from pathlib import Path
from typing import Any, Callable, Iterable, Optional

_UMASK_LOCK = threading.Lock()


def _umask() -> int:
    with _UMASK_LOCK:  # os.umask can only be read by setting it
        m = os.umask(0o022)
        os.umask(m)
    return m


def atomic_write_stream(path, chunks: Iterable[bytes], verify: Optional[Callable[[], None]] = None) -> None:
    """Write the byte ``chunks`` to ``path`` atomically (the old file stays until the rename);
    ``verify`` runs after the last chunk, and an exception there keeps the old file (downloads)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            for block in chunks:
                fh.write(block)
            fh.flush()
            os.fchmod(fh.fileno(), 0o666 & ~_umask())
            os.fsync(fh.fileno())
        if verify is not None:
            verify()
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def atomic_write_bytes(path, data: bytes) -> None:
    atomic_write_stream(path, [data])


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n")


def atomic_write_with(path, writer: Callable[[io.BytesIO], None]) -> None:
    """Call ``writer(buffer)`` and store the buffer atomically (for np.savez, savefig, ...)."""
    buf = io.BytesIO()
    writer(buf)
    atomic_write_bytes(path, buf.getvalue())


def _json_default(o):
    import numpy as np

    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
