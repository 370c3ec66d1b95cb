"""Typed records of a results folder: what one task stores and what a run ends with.

A task (one dataset, frame and input network) yields a :class:`TaskResult`: the frame's own part
(:class:`FrameResult`: its key, the ``optimal`` row and curve, metadata, the evaluated pixels)
and one :class:`MethodResult` per method computed. A *row* is one line of ``per_frame.csv``;
its metric columns follow ONE naming scheme for every criterion (primary: ``auc``, ``opt_auc``,
``ratio``; any further criterion ``<c>``: ``auc_<c>``, ``opt_auc_<c>``, ``ratio_<c>``,
``mean_<c>`` and curves ``<c>_curve``), see :mod:`confbench.metrics.pooling`.
:class:`RunOutcome` collects what a run must report (failures, warnings, overrides, frames
that could not be evaluated) from the records themselves, and decides the exit status.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

import numpy as np

#: bump when the meaning of a stored result changes (invalidates every earlier result)
RESULTS_FORMAT = 4
#: the label of the optimal (oracle) confidence in every table
OPTIMAL = "optimal"
#: statuses that are not results: retried by the next run
RETRY = frozenset({"failed", "skipped"})

#: keys of a metrics result that are not result columns
_NOT_COLUMNS = {"n", "skipped"}


def scalar_results(res: Dict[str, Any]) -> Dict[str, float]:
    """The scalar entries of a frame_result / accumulator result (every one becomes a column)."""
    out = {}
    for k, v in res.items():
        if k in _NOT_COLUMNS or isinstance(v, (bool, np.bool_)):
            continue
        if isinstance(v, (int, float, np.integer, np.floating)):
            out[k] = float(v)
        elif v is None and not k.endswith("curve"):
            out[k] = float("nan")
    return out


def curve_results(res: Dict[str, Any]) -> Dict[str, list]:
    """The curves of a result (``curve``, ``opt_curve``, any ``*_curve``) as float lists."""
    return {k: np.asarray(v, dtype=np.float64).tolist() for k, v in res.items()
            if k.endswith("curve") and v is not None}


@dataclass
class MethodResult:
    """One method on one task: its key (what it was computed from), its per_frame row, its
    curves, and (in memory only) its payload: the npz entries :mod:`confbench.results.store`
    encoded from its confidences at the evaluated pixels (None: nothing to store)."""

    label: str
    key: str
    row: Dict[str, Any]
    curves: Dict[str, list] = field(default_factory=dict)
    parts: Optional[dict] = None
    payload: Optional[Dict[str, np.ndarray]] = None
    pixels_file: Optional[str] = None

    @property
    def status(self) -> str:
        return self.row.get("status", "")

    def to_json(self) -> dict:
        rec = {"key": self.key, "label": self.label, "parts": self.parts, "row": self.row, "curves": self.curves}
        if self.pixels_file:
            rec["pixels_file"] = self.pixels_file
        return rec

    @classmethod
    def from_json(cls, d: dict) -> "MethodResult":
        return cls(label=d.get("label", ""), key=d.get("key", ""), row=d.get("row", {}),
                   curves=d.get("curves", {}), parts=d.get("parts"), pixels_file=d.get("pixels_file"))


@dataclass
class FrameResult:
    """The frame part of a task: the ``optimal`` row and curve, metadata (input description,
    files read, prior correlation, accepted scale warnings) and, in memory only, its payload (the
    npz entries :mod:`confbench.results.store` encoded from the errors and GT at the evaluated
    pixels, stored in ``pixels_file``; None when the protocol aggregates without them)."""

    key: str
    task: str
    row: Dict[str, Any]
    curves: Dict[str, list] = field(default_factory=dict)
    parts: Optional[dict] = None
    meta: Dict[str, Any] = field(default_factory=dict)
    payload: Optional[Dict[str, np.ndarray]] = None
    pixels_file: Optional[str] = None

    @property
    def status(self) -> str:
        return self.row.get("status", "")

    def to_json(self) -> dict:
        rec = {"key": self.key, "task": self.task, "parts": self.parts, "row": self.row,
               "curves": self.curves, "meta": self.meta}
        if self.pixels_file:
            rec["pixels_file"] = self.pixels_file
        return rec

    @classmethod
    def from_json(cls, d: dict) -> "FrameResult":
        return cls(key=d.get("key", ""), task=d.get("task", ""), row=d.get("row", {}), curves=d.get("curves", {}),
                   parts=d.get("parts"), meta=d.get("meta", {}), pixels_file=d.get("pixels_file"))


@dataclass
class TaskResult:
    """What one task computed: the frame part, the methods of its ``todo``, optional maps."""

    frame: FrameResult
    methods: Dict[str, MethodResult] = field(default_factory=dict)
    maps: Optional[Dict[str, np.ndarray]] = None

    def without_arrays(self) -> "TaskResult":
        """The same records without payloads and maps (kept after they are stored)."""
        fr = FrameResult(**{**self.frame.__dict__, "payload": None})
        return TaskResult(fr, {k: MethodResult(**{**m.__dict__, "payload": None}) for k, m in self.methods.items()})


@dataclass
class RunOutcome:
    """What a finished run reports: ``failures`` (methods that raised, inputs refused),
    ``lost`` (tasks whose frame could not be evaluated), ``warnings``, accepted ``overrides``."""

    failures: List[str] = field(default_factory=list)
    lost: List[str] = field(default_factory=list)
    warnings: List[str] = field(default_factory=list)
    overrides: List[str] = field(default_factory=list)
    #: methods the configuration named that could not run on any task (a failure unless --keep-going)
    not_run: List[str] = field(default_factory=list)
    #: methods of ``methods = "auto"`` that did not apply to these inputs (said in one line)
    not_applicable: List[str] = field(default_factory=list)
    keep_going: bool = False
    skip_missing: bool = False

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @classmethod
    def from_json(cls, d: dict) -> "RunOutcome":
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})

    def error(self, out) -> Optional[str]:
        """The one-line error that makes the run exit non-zero, or None when it succeeded."""
        if self.lost and not self.skip_missing:
            return (f"{len(self.lost)} (dataset, input, frame) task(s) could not be evaluated: {self.lost[0]}; "
                    f"pass --skip-missing to accept a partial evaluation (other results: {out})")
        if self.not_run and not self.keep_going:
            return (f"{len(self.not_run)} method(s) asked for by name could not run: {self.not_run[0]}; fix the "
                    f"cause, leave the method out, or pass --keep-going to accept the run without it (results: {out})")
        if self.failures and not self.keep_going:
            return (f"{len(self.failures)} method result(s) failed, e.g. {self.failures[0]}; fix the cause and "
                    f"rerun (finished results are kept), or pass --keep-going to accept the run without them "
                    f"(results: {out})")
        return None
