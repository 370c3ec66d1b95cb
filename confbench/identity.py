"""What a result was computed from: content identities of files and stable keys of records.

A task's results are reused on resume only when its key is unchanged, and the key is built
from the *data read* (each file's size and SHA-256 of its content), the fully resolved
parameters, the protocol and confbench's version — never from the configuration's text.
Touching a file (new mtime, same bytes) keeps its identity; replacing its content changes it.
Hashes are memoised per (path, size, mtime_ns), so a file is read once per process.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Tuple

#: files above this size are hashed on a sample: the first, middle and last MiB plus the size
#: (cost volumes and large .npy stacks; predictions, GT and images are far smaller)
FULL_HASH_LIMIT = 64 * 2**20
_SAMPLE = 2**20
_MEMO: Dict[Tuple[str, int, int], str] = {}


def file_identity(path) -> Optional[Dict[str, Any]]:
    """``{"size": bytes, "sha256": hex}`` of a file (sampled above :data:`FULL_HASH_LIMIT`, marked
    ``"sampled": true``), or None when ``path`` is None. A missing file has ``{"missing": true}``."""
    if path is None:
        return None
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        return {"missing": True}
    memo_key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    digest = _MEMO.get(memo_key)
    sampled = st.st_size > FULL_HASH_LIMIT
    if digest is None:
        h = hashlib.sha256()
        with open(p, "rb") as fh:
            if not sampled:
                for block in iter(lambda: fh.read(1 << 20), b""):
                    h.update(block)
            else:
                for off in (0, st.st_size // 2, st.st_size - _SAMPLE):
                    fh.seek(off)
                    h.update(fh.read(_SAMPLE))
                h.update(str(st.st_size).encode())
        digest = _MEMO[memo_key] = h.hexdigest()
    out = {"size": st.st_size, "sha256": digest}
    if sampled:
        out["sampled"] = True
    return out


def files_identity(files: Mapping[str, Any]) -> Dict[str, Any]:
    """:func:`file_identity` of every (name -> path) entry, names kept."""
    return {k: file_identity(v) for k, v in sorted(files.items()) if v is not None}


def stable_hash(obj: Any, n: int = 20) -> str:
    """Hex digest of a JSON-able record (keys sorted; paths and numpy scalars as strings)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:n]
