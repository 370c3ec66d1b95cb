"""On-disk cache of computed input maps, in the same layout users give predictions in.

For a source named ``name`` and a frame of dataset ``ds`` with id ``fid``
(ids may contain ``/``, which become sub-folders)::

    <cache_dir>/<name>/<ds>/<fid>.pfm          left-view disparity
    <cache_dir>/<name>/<ds>/<fid>_right.pfm    right-view disparity (if computed)
    <cache_dir>/<name>/<ds>/<fid>_s0.pfm ...   stack levels s0..s3 (full, 1/2, 1/4, 1/8)
    <cache_dir>/<name>/<ds>/<fid>.key.json     what the maps were computed from

so ``<cache_dir>/<name>/<ds>`` can be handed back as a ``files`` input root.
PFM maps store NaN-invalid float32 disparity in pixels.

The key file records everything the result depends on (matcher parameters,
OpenCV version, the input images' content identity (:func:`confbench.identity.file_identity`), ...). A
cached entry is used only when its key equals the current key *exactly*;
otherwise the maps are recomputed and overwritten -- a changed parameter is
never silently reused. Every file is written atomically by
:mod:`confbench.io`'s writers (a hidden temporary file in the same folder,
then ``os.replace``), the key file last and after removing the old key first, so an interrupted write never leaves a key that
vouches for maps it did not produce.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, Optional

import numpy as np

from ..errors import ConfbenchError
from ..frame import Frame
from .base import InputMaps

N_LEVELS = 4


def _io():
    """The project's disparity reader/writer and atomic byte writer (imported lazily)."""
    from ..io import atomic_write_bytes, read_disparity, write_disparity

    return read_disparity, write_disparity, atomic_write_bytes


from ..naming import slug as safe_name  # noqa: E402  (the one slug function)


def frame_dir(cache_dir, source_name: str, frame: Frame) -> Path:
    """``<cache_dir>/<source>/<dataset>``: the folder holding that source's maps for a dataset."""
    return Path(cache_dir) / safe_name(source_name) / safe_name(frame.dataset or "dataset")


def cache_paths(cache_dir, source_name: str, frame: Frame) -> Dict[str, object]:
    """Paths of one frame's cached maps: ``disparity``, ``right``, ``stack`` (list of 4), ``key``."""
    base = frame_dir(cache_dir, source_name, frame) / frame.frame_id
    stem, parent = base.name, base.parent
    return {"disparity": parent / f"{stem}.pfm",
            "right": parent / f"{stem}_right.pfm",
            "stack": [parent / f"{stem}_s{k}.pfm" for k in range(N_LEVELS)],
            "key": parent / f"{stem}.key.json"}


def _normalise(key: dict) -> dict:
    return json.loads(json.dumps(key, sort_keys=True, default=str))


def load_cached(cache_dir, source_name: str, frame: Frame, key: dict, *,
                with_right: bool = True, with_stack: bool = True) -> Optional[InputMaps]:
    """The cached maps of ``frame`` if their key equals ``key`` and every wanted file reads; else None.

    A stale key, a missing file or a file that fails to read all count as a
    miss (the caller recomputes and overwrites).
    """
    paths = cache_paths(cache_dir, source_name, frame)
    try:
        stored = json.loads(Path(paths["key"]).read_text())
    except (OSError, ValueError):
        return None
    if stored.get("key") != _normalise(key):
        return None
    read_disparity = _io()[0]
    want = [("disparity", paths["disparity"])]
    if with_right:
        want.append(("right", paths["right"]))
    if with_stack:
        want += [(f"s{k}", p) for k, p in enumerate(paths["stack"])]
    maps = {}
    try:
        for label, p in want:
            maps[label] = read_disparity(p, fmt="pfm")
    except (ConfbenchError, OSError):
        return None
    stack = np.stack([maps[f"s{k}"] for k in range(N_LEVELS)]) if with_stack else None
    return InputMaps(disparity=maps["disparity"], right_disparity=maps.get("right"), stack=stack,
                     files={**{label: str(p) for label, p in want}, "cache_key": str(paths["key"])})


def store_cached(cache_dir, source_name: str, frame: Frame, key: dict, maps: InputMaps) -> Dict[str, str]:
    """Write ``maps`` and then ``key`` (atomically); return ``{label: path}`` and fill ``maps.files``."""
    _, write_disparity, atomic_write_bytes = _io()
    paths = cache_paths(cache_dir, source_name, frame)
    keyp = Path(paths["key"])
    if keyp.exists():
        keyp.unlink()  # the old key must not vouch for half-rewritten maps
    todo = [("disparity", paths["disparity"], maps.disparity)]
    if maps.right_disparity is not None:
        todo.append(("right", paths["right"], maps.right_disparity))
    if maps.stack is not None:
        if maps.stack.shape[0] != N_LEVELS:
            raise ConfbenchError(f"stack must have {N_LEVELS} levels, got shape {maps.stack.shape}")
        todo += [(f"s{k}", paths["stack"][k], maps.stack[k]) for k in range(N_LEVELS)]
    written = {}
    for label, p, arr in todo:
        write_disparity(p, np.asarray(arr, np.float32))
        written[label] = str(p)
    record = {"key": _normalise(key), "source": source_name, "dataset": frame.dataset,
              "frame_id": frame.frame_id, "files": written}
    atomic_write_bytes(keyp, json.dumps(record, indent=1, sort_keys=True).encode("utf-8"))
    written["cache_key"] = str(keyp)
    maps.files.update(written)
    return written
