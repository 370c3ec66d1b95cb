"""Confidence maps out of a run (``--save-confidence DIR[:fmt=pfm|npy|png16]``).

Every method's map of every evaluated frame is written, oriented higher = more confident (methods
that output an uncertainty are negated, as the evaluation ranks them), to::

    DIR/<dataset>/<input>/<method>/<frame_id>.<pfm|npy|png>     (dataset, input, method: slugs)

so the ``precomputed`` method reads a folder back as it is (``root = DIR/<dataset>/<input>/<method>``;
for png16 add ``invalid = 0``). Formats:

* ``pfm`` (default), ``npy``: float32, exact; NaN where the method gave no confidence;
* ``png16``: 16-bit PNG, per frame ``q = 1 + round(65534 (c - min) / (max - min))`` (``1`` for a
  constant map) and ``q = 0`` where there is no confidence, so ``q / 65535`` ranks as ``c`` up to
  the quantisation (ties may merge: AUCs equal within it, not exactly); each frame's ``min`` /
  ``max`` are in the manifest. Per-frame scaling is what the field's confidence PNGs do (AUC.py
  reads ``png / 65535``), so per-image protocols rank the same; a POOLED protocol compares
  confidences across frames, which per-frame scaling changes: use pfm / npy for those.

``DIR/manifest.json`` (written at the end of the run) lists every map: dataset, input, method,
frame, file (relative to DIR), format, min, max, and the conventions above. Each task first writes
its own part (``DIR/.parts/<task>.json``), so parallel executors never write one file at once.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

from ..atomic import atomic_write_text
from ..errors import ConfigError
from ..naming import slug

SUFFIX = {"pfm": ".pfm", "npy": ".npy", "png16": ".png"}
MANIFEST = "manifest.json"
PARTS = ".parts"


def map_path(spec: dict, dataset: str, input_name: str, method: str, frame_id: str) -> Path:
    """Where the map of one (dataset, input, method, frame) goes."""
    parts = Path(str(frame_id)).parts
    if not parts or any(p in ("", ".", "..") for p in parts) or Path(str(frame_id)).is_absolute():
        raise ConfigError(f"frame id {frame_id!r} cannot name a file under {spec['dir']}")
    return Path(spec["dir"], slug(dataset), slug(input_name), slug(method), *parts).with_suffix(SUFFIX[spec["fmt"]])


def write_map(path: Path, conf: np.ndarray, fmt: str) -> Dict[str, Optional[float]]:
    """Write one oriented map; returns its finite ``min`` / ``max`` (None when it has none)."""
    c = np.asarray(conf, np.float32)
    fin = np.isfinite(c)
    lo, hi = (float(c[fin].min()), float(c[fin].max())) if fin.any() else (None, None)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp" + path.suffix)
    if fmt == "pfm":
        from ..io.pfm import write_pfm

        write_pfm(tmp, np.where(fin, c, np.nan).astype(np.float32))
    elif fmt == "npy":
        with open(tmp, "wb") as fh:
            np.save(fh, np.where(fin, c, np.nan).astype(np.float32), allow_pickle=False)
    else:
        import cv2

        q = np.zeros(c.shape, np.uint16)
        if lo is not None:
            span = hi - lo
            scaled = (c[fin].astype(np.float64) - lo) / span if span > 0 else np.zeros(int(fin.sum()))
            q[fin] = (1 + np.round(65534 * scaled)).astype(np.uint16)
        if not cv2.imwrite(str(tmp), q):
            raise OSError(f"could not write {tmp}")
    tmp.replace(path)
    return {"min": lo, "max": hi}


def write_task_part(spec: dict, task_relpath: str, entries: List[dict]) -> None:
    """The maps one task wrote, over what an earlier run of the task wrote for other methods
    (merged into the manifest at the end of the run)."""
    path = Path(spec["dir"], PARTS, slug(task_relpath) + ".json")
    old = json.loads(path.read_text()) if path.is_file() else []
    new = {e["method"] for e in entries}
    atomic_write_text(path, json.dumps([e for e in old if e["method"] not in new] + entries, indent=1))


def missing(spec: dict, dataset: str, input_name: str, method: str, frame_id: str) -> bool:
    return not map_path(spec, dataset, input_name, method, frame_id).is_file()


def write_manifest(spec: dict) -> Path:
    """``DIR/manifest.json`` from every task's part (maps of earlier runs into DIR included)."""
    root = Path(spec["dir"])
    entries = []
    for p in sorted((root / PARTS).glob("*.json")):
        entries += json.loads(p.read_text())
    entries.sort(key=lambda e: (e["dataset"], e["input"], e["method"], e["frame"]))
    doc = {"format": spec["fmt"], "orientation": "higher = more confident (uncertainties negated)",
           "layout": "<dataset>/<input>/<method>/<frame_id>.<ext> (slugs; frame ids may hold '/')",
           "png16": "q = 1 + round(65534 (c - min) / (max - min)) per frame, q = 0: no confidence; read back "
                    "with precomputed, invalid = 0 (q / 65535 ranks as c within a frame up to the quantisation; "
                    "per-frame scaling changes the order ACROSS frames: pooled protocols need pfm / npy)",
           "read_back": "method precomputed with root = DIR/<dataset>/<input>/<method>", "maps": entries}
    out = root / MANIFEST
    atomic_write_text(out, json.dumps(doc, indent=1))
    return out
