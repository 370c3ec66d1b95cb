"""The results folder: the interface between ``confbench run`` and table/plot/compare/report.

::

    run.json            configuration, protocol (+ its text), every method's full record, inputs'
                        provenance, prior, versions, machine, git revision, overrides, failures,
                        the manifest of planned (task, methods); no absolute path of this machine
    tasks/<dataset>/<input>/<frame>/
        frame.json      the frame's key and key parts, its 'optimal' row and curve, meta
        frame.npz       the evaluated pixels: err (px), gt (px), row-major pixel order
        m-<method>.json one method's key and key parts, row and curves
        m-<method>.npz  its payload: a tie table or its oriented confidences at the same pixels
                        (what is kept depends on the protocol and store mode:
                        :mod:`confbench.results.store`; nothing for per-image protocols)
    per_frame.csv       one row per (dataset, input, frame, method)
    summary.csv         one row per (dataset, input, method), incl. "optimal"
    curves.npz          aggregated curves, key "dataset|input|method" (+ "|<name>" for extra curves)
    statistics.json     bootstrap intervals and best-vs-runner-up tests (:mod:`confbench.results.statistics`)
    maps/               confidence maps of the first frame(s), for figures
    tables/, plots/     written by ``confbench table`` / ``confbench plot``

Every file is written atomically (npz before its json: a json marks its result complete), so a
run killed at any moment resumes with nothing lost or half-read. A (task, method) result is
reused only when its key equals the current one (:mod:`confbench.run.plan`). This module is the
only code that reads or writes these files; its records are :mod:`confbench.results.records`.
"""
from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any, Dict, Iterator, List, NamedTuple, Optional, Tuple

import numpy as np

from ..atomic import atomic_write_json, atomic_write_with
from ..errors import ConfigError
from .records import OPTIMAL, RETRY, FrameResult, MethodResult, TaskResult

FRAME_FILE = "frame.json"
RUN_FILE = "run.json"


def task_dir(out, relpath: str) -> Path:
    """The folder of one task (``relpath``: ``<dataset>/<input>/<frame>`` slugs)."""
    return Path(out) / "tasks" / relpath


def method_file(label: str) -> str:
    from ..naming import slug

    return f"m-{slug(label)}.json"


def _read_json(path: Path) -> Optional[dict]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # absent, or unreadable (cannot happen with atomic writes): recompute


def read_task(out, relpath: str, labels) -> Tuple[Optional[FrameResult], Dict[str, Optional[MethodResult]]]:
    """The stored frame record and method records of one task (None where absent)."""
    d = task_dir(out, relpath)
    fr = _read_json(d / FRAME_FILE)
    mrecs = {}
    for label in labels:
        m = _read_json(d / method_file(label))
        mrecs[label] = MethodResult.from_json(m) if m is not None else None
    return (FrameResult.from_json(fr) if fr is not None else None), mrecs


def is_current(rec, key: str, folder: Path) -> bool:
    """Whether a stored record is a finished result under ``key`` (its pixels present when ok)."""
    if rec is None or rec.key != key or rec.status in RETRY:
        return False
    return not rec.pixels_file or (folder / rec.pixels_file).exists()


def write_task(out, relpath: str, result: TaskResult) -> None:
    """Store one task's results (pixels first, then the json that marks each part complete)."""
    d = task_dir(out, relpath)
    frame = result.frame
    if frame.payload is not None:
        atomic_write_with(d / "frame.npz", lambda b: np.savez(b, **frame.payload))
        frame.pixels_file = "frame.npz"
    for label, m in result.methods.items():
        if m.payload is not None:
            name = method_file(label)[:-5] + ".npz"
            atomic_write_with(d / name, lambda b, p=m.payload: np.savez(b, **p))
            m.pixels_file = name
        atomic_write_json(d / method_file(label), sanitize_paths(m.to_json(), out))
    if result.maps:
        atomic_write_with(Path(out) / "maps" / (relpath + ".npz"),
                          lambda b: np.savez_compressed(b, **result.maps))
    atomic_write_json(d / FRAME_FILE, sanitize_paths(frame.to_json(), out))


def remove_temp_files(out) -> int:
    """Delete ``.*.tmp`` files left by a kill in the middle of an atomic write (never read), in the
    task results and in the folder's own input cache (``cache/``; a cache elsewhere may be shared
    by a run in progress and is left alone)."""
    n = 0
    for sub in ("tasks", "cache"):
        d = Path(out) / sub
        for tmp in d.rglob(".*.tmp") if d.is_dir() else []:
            tmp.unlink()
            n += 1
    return n


# --------------------------------------------------------------------------- paths


_PKG = Path(__file__).resolve().parents[1]
_ABS_IN_TEXT = re.compile(r"(^|[\s(\[='\"])(/[^\s:;,'\"()\[\]]+)")


def relative_path(path, base) -> str:
    """``path`` relative to folder ``base`` (POSIX separators), for files written into results."""
    try:
        return Path(os.path.relpath(Path(path).resolve(), Path(base).resolve())).as_posix()
    except ValueError:  # another drive (Windows)
        return Path(path).name


def _rel(path: str, out: Path) -> str:
    p = Path(path)
    try:
        return "confbench/" + p.resolve().relative_to(_PKG).as_posix()
    except ValueError:
        return relative_path(p, out)


def sanitize_paths(obj, out) -> Any:
    """``obj`` with every absolute path rewritten: files of the confbench package as
    ``confbench/...``, others relative to the results folder ``out`` (results name no absolute
    path of the machine that made them)."""
    if isinstance(obj, dict):
        return {k: sanitize_paths(v, out) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [sanitize_paths(v, out) for v in obj]
    if isinstance(obj, Path):
        obj = str(obj)
    if isinstance(obj, str):
        if os.path.isabs(obj) and len(obj) > 1 and not obj.startswith("//") and "\n" not in obj and " " not in obj:
            return _rel(obj, Path(out))
        if "/" in obj:  # a message naming files: rewrite the absolute paths inside it
            return _ABS_IN_TEXT.sub(lambda m: m.group(1) + _rel(m.group(2), Path(out)), obj)
    return obj


def write_run_json(out, meta: dict) -> None:
    atomic_write_json(Path(out) / RUN_FILE, sanitize_paths(meta, out))


# --------------------------------------------------------------------------- reading


def read_run_json(out) -> dict:
    p = Path(out) / RUN_FILE
    try:
        meta = json.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{out}: not a confbench results folder (run.json missing)") from None
    except ValueError:
        raise ConfigError(f"{p} is not valid JSON; rerun 'confbench run --out {out}' to rebuild it") from None
    if "manifest" not in meta:
        raise ConfigError(f"{p} has no manifest of its results (not written by 'confbench run'); "
                          f"rerun 'confbench run --out {out}' with its configuration")
    return meta


def manifest(meta: dict) -> List[dict]:
    """The planned tasks of a run: ``{"dir", "dataset", "input", "frame", "methods": [labels]}``."""
    return meta.get("manifest", [])


def method_order(meta: dict, present) -> List[str]:
    """``present`` method labels in the run's configured order (unknown ones last, optimal dropped)."""
    order = [m for m in meta.get("method_order", list(meta.get("methods", {}))) if m in present]
    return order + [m for m in present if m not in order and m != OPTIMAL]


def entry_frames(out, dataset: str, input: str, method: str, meta: Optional[dict] = None) -> List[tuple]:
    """``(frame_id, task dir, frame payload file, method payload file or None)`` of every frame of
    (dataset, input) where ``method`` (or, for ``"optimal"``, the frame) has a stored result with
    a payload, in sorted frame order: what pooling reads (:func:`load_parts`)."""
    out = Path(out)
    meta = meta or read_run_json(out)
    items = sorted((t for t in manifest(meta) if t["dataset"] == dataset and t["input"] == input),
                   key=lambda t: t["frame"])
    entries = []
    for t in items:
        fr, mrecs = read_task(out, t["dir"], [] if method == OPTIMAL else [method])
        if fr is None or fr.status != "ok" or not fr.pixels_file:
            continue
        mfile = None
        if method != OPTIMAL:
            rec = mrecs[method]
            if rec is None or rec.status != "ok" or not rec.pixels_file:
                continue
            mfile = rec.pixels_file
        entries.append((t["frame"], t["dir"], fr.pixels_file, mfile))
    return entries


def _payload(path: Path) -> tuple:
    from .store import decode

    with np.load(path) as z:
        return decode(z)


class _LazyPart:
    """``(err, conf, gt, table)`` of one stored frame, each payload decoded on first use (a
    histogram pass over a method's confidences never decodes the frame's errors)."""

    __slots__ = ("_d", "_ffile", "_mfile", "_frame", "_method")

    def __init__(self, d: Path, ffile: str, mfile: Optional[str]):
        self._d, self._ffile, self._mfile = d, ffile, mfile
        self._frame = self._method = None

    def _m(self) -> tuple:
        if self._method is None:
            from .store import Table

            conf = table = None
            if self._mfile is not None:
                kind, ma = _payload(self._d / self._mfile)
                if kind == "table":
                    table = Table(ma["values"], ma["counts"], ma["sums"])
                else:
                    conf = ma["conf"]
            self._method = (conf, table)
        return self._method

    def _f(self) -> dict:
        if self._frame is None:
            self._frame = _payload(self._d / self._ffile)[1]
        return self._frame

    def __len__(self) -> int:
        return 4

    def __getitem__(self, i):
        if isinstance(i, slice):
            return tuple(self[k] for k in range(4)[i])
        if i == 0:
            return self._f()["err"]
        if i == 2:
            return self._f().get("gt")
        return self._m()[0 if i == 1 else 1]


def load_frames(out, entries, frame_for_tables: bool = True) -> Iterator:
    """``(err, conf, gt, table)`` of each entry, decoded lazily: the frame parts a pooled
    reduction reads (:mod:`confbench.metrics.reduction`). Without ``frame_for_tables``, a
    tie-table method's part gives no errors (its passes read the table alone)."""
    for fid, rel, ffile, mfile in entries:
        p = _LazyPart(task_dir(out, rel), ffile, mfile)
        if not frame_for_tables and p[3] is not None:
            p._frame = {"err": None}
        yield p


def load_parts(out, entries, frame_for_tables: bool = True) -> Iterator:
    """:class:`confbench.results.store.Part` of each entry of :func:`entry_frames`, one at a time
    (without ``frame_for_tables``, a method stored as a tie table comes without the frame's
    errors and GT: its pooled passes read the table alone)."""
    from .store import Part

    for (fid, *_), p in zip(entries, load_frames(out, entries, frame_for_tables)):
        yield Part(fid, p[0], p[2], p[1], p[3])


def iter_parts(out, dataset: str, input: str, method: str, meta: Optional[dict] = None) -> Iterator:
    """The stored frames of one entry (:class:`~confbench.results.store.Part`), in frame order."""
    return load_parts(out, entry_frames(out, dataset, input, method, meta))


def iter_pixels(out, dataset: str, input: str, method: str, meta: Optional[dict] = None
                ) -> Iterator[Tuple[str, np.ndarray, Optional[np.ndarray], np.ndarray]]:
    """``(frame_id, err, conf, gt)`` per evaluated frame of (dataset, input), in sorted frame order:
    1-D arrays at the evaluated pixels, ``err`` and ``gt`` in px, ``conf`` oriented (higher = more
    confident, non-finite ranked lowest) or None for ``method == "optimal"``. Needs pixel payloads:
    a method stored as a tie table (the exact store's choice for tie-heavy methods) or a frame
    stored without GT is refused, naming the store mode that keeps them."""
    for p in iter_parts(out, dataset, input, method, meta):
        if p.table is not None or p.gt is None:
            raise ConfigError(f"{out}: {dataset}/{input}/{p.frame} keeps {'a tie table of ' + method if p.table is not None else 'no GT'} "
                              "(store mode 'exact'); rerun with [store] mode = \"pixels\" to keep every pixel")
        yield p.frame, p.err, p.conf, p.gt


def iter_tasks(out, meta: Optional[dict] = None
               ) -> Iterator[Tuple[dict, Optional[FrameResult], Dict[str, Optional[MethodResult]]]]:
    """``(manifest entry, frame record, {label: method record})`` for every planned task."""
    meta = meta or read_run_json(out)
    for t in manifest(meta):
        fr, mrecs = read_task(out, t["dir"], t["methods"])
        yield t, fr, mrecs


class Results(NamedTuple):
    """A results folder read back: run.json, per_frame.csv, summary.csv, curves.npz (the stored
    statistics: :func:`confbench.results.statistics.read_statistics`)."""

    meta: dict
    per_frame: Any
    summary: Any
    curves: Dict[str, np.ndarray]


def read_results(out) -> Results:
    """Load a results folder; errors name the missing file and the command that rebuilds it."""
    from .csvread import read_results_csv

    out = Path(out)
    if not out.is_dir():
        raise ConfigError(f"{out}: no such folder; give the results folder 'confbench run' wrote (it prints it on "
                          f"its last line, 'results: ...'; by default under confbench-runs/)")
    for n in [RUN_FILE, "per_frame.csv", "summary.csv", "curves.npz"]:
        if not (out / n).exists():
            raise ConfigError(f"{out}: not a complete confbench results folder ({n} missing); "
                              f"rerun 'confbench run --out {out}' to resume it")
    meta = read_run_json(out)
    pf = read_results_csv(out / "per_frame.csv")
    sm = read_results_csv(out / "summary.csv")
    with np.load(out / "curves.npz") as z:
        curves = {k: z[k] for k in z.files}
    return Results(meta, pf, sm, curves)


def pooled_reduction(out, entries, pool=None):
    """The :class:`~confbench.metrics.reduction.Reduction` over stored frames ``entries``
    (:func:`~confbench.results.folder.entry_frames`): one partition in frame order here, or the
    ``pool``'s partitions on a cluster."""
    from functools import partial

    from ..metrics.reduction import Reduction

    frames = partial(load_frames, Path(out))
    method_frames = partial(load_frames, Path(out), frame_for_tables=False)
    if pool is None:
        return Reduction(frames, [entries], method_frames=method_frames)
    return pool.reduction(frames, entries, method_frames)
