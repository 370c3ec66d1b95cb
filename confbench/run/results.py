"""The results folder: the interface between ``confbench run`` and table/plot/compare/report.

::

    run.json            configuration, protocol (+ its text), every method's full record, inputs'
                        provenance, prior, versions, machine, git revision, overrides, failures,
                        the manifest of planned (task, methods); no absolute path of this machine
    tasks/<dataset>/<input>/<frame>/
        frame.json      the frame's key and key parts, its 'optimal' row and curve, meta
        frame.npz       the evaluated pixels: err (px), gt (px), row-major pixel order
        m-<method>.json one method's key and key parts, row and curves
        m-<method>.npz  its confidence at the same pixels (oriented: higher = more confident)
    per_frame.csv       one row per (dataset, input, frame, method)
    summary.csv         one row per (dataset, input, method), incl. "optimal"
    curves.npz          aggregated curves, key "dataset|input|method" (+ "|<name>" for extra curves)
    maps/               confidence maps of the first frame(s), for figures
    tables/, plots/     written by ``confbench table`` / ``confbench plot``

Every file is written atomically (npz before its json: a json marks its result complete), so a
run killed at any moment resumes with nothing lost or half-read. A (task, method) result is
reused only when its key equals the current one (:mod:`confbench.run.plan`).
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple

import numpy as np

from ..atomic import atomic_write_json, atomic_write_with
from ..errors import ConfigError
from .identity import relative_path
from .plan import OPTIMAL, Task, slug

FRAME_FILE = "frame.json"
#: statuses that are not results: retried by the next run
RETRY = {"failed", "skipped"}


def task_dir(out: Path, task: Task) -> Path:
    return Path(out) / "tasks" / task.relpath()


def method_file(label: str) -> str:
    return f"m-{slug(label)}.json"


def _read_json(path: Path) -> Optional[dict]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # absent, or unreadable (cannot happen with atomic writes): recompute


def stored(out: Path, task: Task) -> Tuple[Optional[dict], Dict[str, Optional[dict]]]:
    """The stored frame record and method records of ``task`` (None where absent)."""
    d = task_dir(out, task)
    return _read_json(d / FRAME_FILE), {m.label: _read_json(d / method_file(m.label)) for m in task.methods}


def is_current(rec: Optional[dict], key: str, folder: Path) -> bool:
    """Whether a stored record is a finished result under ``key`` (its pixels present when ok)."""
    if not rec or rec.get("key") != key or rec.get("row", {}).get("status") in RETRY:
        return False
    pf = rec.get("pixels_file")
    return not pf or (folder / pf).exists()


_REASONS = [
    (("frame", "input", "files"), "prediction file changed"),
    (("frame", "input", "source"), "input settings changed"),
    (("frame", "frame", "files", "gt"), "GT file changed"),
    (("frame", "frame", "files"), "frame files (images / masks) changed"),
    (("frame", "frame"), "GT decoding changed"),
    (("frame", "protocol"), "protocol changed"),
    (("frame", "confbench"), "confbench version changed"),
    (("frame", "format"), "results format changed"),
    (("frame", "sanity_check"), "sanity-check setting changed"),
    (("method",), "method parameters or weights changed"),
    (("files",), "confidence file changed"),
    (("reldepth",), "relative-depth prior changed"),
]


def stale_reason(old_parts: Optional[dict], new_parts: dict) -> str:
    """Why a stored result no longer applies, in words ("prediction file changed")."""
    if not old_parts:
        return "computed by an older confbench"

    def get(d, path):
        for p in path:
            if not isinstance(d, dict):
                return None
            d = d.get(p)
        return d

    for path, why in _REASONS:
        a, b = get(old_parts, path), get(new_parts, path)
        if json.dumps(a, sort_keys=True, default=str) != json.dumps(b, sort_keys=True, default=str):
            return why
    return "inputs changed"


def write_task(out: Path, task: Task, result: Dict[str, Any]) -> None:
    """Store one task's results (pixels first, then the json that marks each part complete)."""
    d = task_dir(out, task)
    pixels = result.get("pixels")
    frame_rec = {"key": task.frame_key, "task": task.key, "parts": task.key_parts["frame"],
                 "row": result["optimal"]["row"], "curves": result["optimal"].get("curves", {}),
                 "meta": _sanitize(result.get("meta", {}), out)}
    if pixels is not None:
        atomic_write_with(d / "frame.npz", lambda b: np.savez(b, **pixels))
        frame_rec["pixels_file"] = "frame.npz"
    for label, entry in result["methods"].items():
        rec = {"key": entry["key"], "label": label, "parts": task.key_parts.get(label),
               "row": entry["row"], "curves": entry.get("curves", {})}
        conf = entry.get("conf")
        if conf is not None:
            name = method_file(label)[:-5] + ".npz"
            atomic_write_with(d / name, lambda b, c=conf: np.savez(b, conf=c))
            rec["pixels_file"] = name
        atomic_write_json(d / method_file(label), _sanitize(rec, out))
    if result.get("maps"):
        atomic_write_with(Path(out) / "maps" / (task.relpath() + ".npz"),
                          lambda b: np.savez_compressed(b, **result["maps"]))
    atomic_write_json(d / FRAME_FILE, frame_rec)


def remove_temp_files(out: Path) -> int:
    """Delete ``.*.tmp`` files left by a kill in the middle of an atomic write (never read)."""
    n = 0
    for tmp in (Path(out) / "tasks").rglob(".*.tmp") if (Path(out) / "tasks").is_dir() else []:
        tmp.unlink()
        n += 1
    return n


# --------------------------------------------------------------------------- paths


_PKG = Path(__file__).resolve().parents[1]


def _sanitize(obj, out: Path):
    """``obj`` with every absolute path rewritten: files of the confbench package as
    ``confbench/...``, others relative to the results folder ``out``."""
    if isinstance(obj, dict):
        return {k: _sanitize(v, out) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_sanitize(v, out) for v in obj]
    if isinstance(obj, Path):
        obj = str(obj)
    if isinstance(obj, str):
        if os.path.isabs(obj) and len(obj) > 1 and not obj.startswith("//") and "\n" not in obj and " " not in obj:
            return _rel(obj, out)
        if "/" in obj:  # a message naming files: rewrite the absolute paths inside it
            return _ABS_IN_TEXT.sub(lambda m: m.group(1) + _rel(m.group(2), out), obj)
    return obj


_ABS_IN_TEXT = __import__("re").compile(r"(^|[\s(\[='\"])(/[^\s:;,'\"()\[\]]+)")


def _rel(path: str, out: Path) -> str:
    p = Path(path)
    try:
        return "confbench/" + p.resolve().relative_to(_PKG).as_posix()
    except ValueError:
        return relative_path(p, out)


def sanitize_paths(obj, out) -> Any:
    """Public form of the path rewriting used for run.json (see :func:`_sanitize`)."""
    return _sanitize(obj, Path(out))


def write_run_json(out: Path, meta: dict) -> None:
    atomic_write_json(Path(out) / "run.json", _sanitize(meta, Path(out)))


# --------------------------------------------------------------------------- reading


def read_run_json(out) -> dict:
    p = Path(out) / "run.json"
    try:
        return json.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{out}: not a confbench results folder (run.json missing)") from None
    except ValueError:
        raise ConfigError(f"{p} is not valid JSON; rerun 'confbench run --out {out}' to rebuild it") from None


def manifest(meta: dict) -> List[dict]:
    """The planned tasks of a run: ``{"dir", "dataset", "input", "frame", "methods": [labels]}``."""
    return meta.get("manifest", [])


def iter_pixels(out, dataset: str, input: str, method: str) -> Iterator[Tuple[str, np.ndarray, Optional[np.ndarray], np.ndarray]]:
    """``(frame_id, err, conf, gt)`` per evaluated frame of (dataset, input), in sorted frame order:
    1-D arrays at the evaluated pixels, ``err`` and ``gt`` in px, ``conf`` oriented (higher = more
    confident, non-finite ranked lowest) or None for ``method == "optimal"``. Frames where the
    method did not produce a result are left out."""
    out = Path(out)
    meta = read_run_json(out)
    items = sorted((t for t in manifest(meta) if t["dataset"] == dataset and t["input"] == input),
                   key=lambda t: t["frame"])
    for t in items:
        d = out / "tasks" / t["dir"]
        fr = _read_json(d / FRAME_FILE)
        if not fr or fr.get("row", {}).get("status") != "ok" or not fr.get("pixels_file"):
            continue
        with np.load(d / fr["pixels_file"]) as z:
            err, gt = z["err"], z["gt"]
        conf = None
        if method != OPTIMAL:
            rec = _read_json(d / method_file(method))
            if not rec or rec.get("row", {}).get("status") != "ok" or not rec.get("pixels_file"):
                continue
            with np.load(d / rec["pixels_file"]) as z:
                conf = z["conf"]
        yield t["frame"], err, conf, gt


def iter_records(out, meta: Optional[dict] = None) -> Iterator[Tuple[dict, Optional[dict], Dict[str, Optional[dict]]]]:
    """``(manifest entry, frame record, {label: method record})`` for every planned task."""
    out = Path(out)
    meta = meta or read_run_json(out)
    for t in manifest(meta):
        d = out / "tasks" / t["dir"]
        yield t, _read_json(d / FRAME_FILE), {m: _read_json(d / method_file(m)) for m in t["methods"]}


def read_results(out):
    """Load a results folder: (run.json, per_frame, summary, curves). Errors name the missing file."""
    import pandas as pd

    out = Path(out)
    for n in ["run.json", "per_frame.csv", "summary.csv", "curves.npz"]:
        if not (out / n).exists():
            raise ConfigError(f"{out}: not a complete confbench results folder ({n} missing); "
                              f"rerun 'confbench run --out {out}' to resume it")
    meta = read_run_json(out)
    pf = pd.read_csv(out / "per_frame.csv", keep_default_na=False, na_values=[""])
    sm = pd.read_csv(out / "summary.csv", keep_default_na=False, na_values=[""])
    with np.load(out / "curves.npz") as z:
        curves = {k: z[k] for k in z.files}
    return meta, pf, sm, curves
