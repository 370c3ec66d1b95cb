"""File checksums (sha256) recorded for every model and weight file a run used."""
from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Dict, Tuple

_CACHE: Dict[Tuple[str, float, int], str] = {}


def sha256_file(path, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes, streamed; cached per (path, mtime, size) within a process."""
    path = Path(path)
    st = os.stat(path)
    key = (str(path.resolve()), st.st_mtime, st.st_size)
    if key not in _CACHE:
        h = hashlib.sha256()
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(chunk), b""):
                h.update(block)
        _CACHE[key] = h.hexdigest()
    return _CACHE[key]
