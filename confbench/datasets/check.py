"""Deep validation of a discovered dataset: load every GT, mask and image.

:func:`deep_check` appends to a :class:`CheckReport`:

* problems: an unreadable file (images are decoded in full), left/right/GT/mask size mismatch, GT with no
  valid pixel (each names the frame and file; every frame is checked);
* notes: one line per frame (size, valid GT share, disparity range in pixels,
  mask shares, ndisp) and a summary line.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

from ..errors import ConfbenchError
from ..frame import Frame


@dataclass
class CheckReport:
    """Outcome of validating a dataset layout: frames found and every problem seen."""

    dataset: str
    root: str
    frames: List[Frame] = field(default_factory=list)
    problems: List[str] = field(default_factory=list)
    notes: List[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def _size(path, what, fid, problems) -> Optional[tuple]:
    from ..io.images import read_image

    if path is None:
        return None
    try:  # decoded in full: a PNG with a good header but truncated data must be reported here
        return tuple(read_image(path).shape[:2])
    except ConfbenchError as exc:
        problems.append(f"{fid}: {what} unreadable: {exc}")
        return None


def _hw(s) -> str:
    return f"{s[1]}x{s[0]}"


def check_frame(frame, problems: list) -> Optional[str]:
    """Check one frame; append problems; return its note line (None if the GT could not be read)."""
    fid = frame.frame_id
    ls = _size(frame.left_path, "left image", fid, problems)
    rs = _size(frame.right_path, "right image", fid, problems)
    if ls and rs and ls != rs:
        problems.append(f"{fid}: left image {frame.left_path} is {_hw(ls)} but right image {frame.right_path} is {_hw(rs)}")
    if frame.gt is None:
        return f"{fid}: {_hw(ls) if ls else '?'} (W x H), no ground truth"
    try:
        gt = frame.gt.load()
    except ConfbenchError as exc:
        problems.append(f"{fid}: ground truth unreadable: {exc}")
        return None
    if ls and gt.shape != ls:
        problems.append(f"{fid}: ground truth {frame.gt.path} is {_hw(gt.shape)} but left image is {_hw(ls)}")
    valid = np.isfinite(gt) & (gt > 0)
    n = int(valid.sum())
    parts = [f"{fid}: {_hw(gt.shape)} (W x H)"]
    if n == 0:
        problems.append(f"{fid}: ground truth {frame.gt.path} has no valid pixel")
        parts.append("GT valid 0%")
    else:
        lo, hi = float(gt[valid].min()), float(gt[valid].max())
        parts.append(f"GT valid {100.0 * n / gt.size:.1f}% ({n} px)")
        parts.append(f"disparity {lo:.2f}..{hi:.2f} px")
        if frame.ndisp is not None:
            parts.append(f"ndisp {frame.ndisp}")
            if hi >= frame.ndisp:
                parts.append(f"(max GT {hi:.2f} >= ndisp)")
    if frame.gt_right is not None:
        try:
            gr = frame.gt_right.load()
            if gr.shape != gt.shape:
                problems.append(f"{fid}: right ground truth {frame.gt_right.path} is {_hw(gr.shape)} but left GT is {_hw(gt.shape)}")
            else:
                parts.append("right GT ok")
        except ConfbenchError as exc:
            problems.append(f"{fid}: right ground truth unreadable: {exc}")
    for name, mf in sorted(frame.masks.items()):
        try:
            m = mf.load()
        except ConfbenchError as exc:
            problems.append(f"{fid}: mask '{name}' unreadable: {exc}")
            continue
        if m.shape != gt.shape:
            problems.append(f"{fid}: mask '{name}' {mf.path} is {_hw(m.shape)} but ground truth is {_hw(gt.shape)}")
            continue
        mv = int((m & valid).sum())
        parts.append(f"mask {name} {100.0 * mv / gt.size:.1f}% ({mv} px with GT)")
    return ", ".join(parts)


def deep_check(report: CheckReport) -> CheckReport:
    """Load every frame of ``report.frames``; append problems and notes (see the module docstring)."""
    sizes, ok = set(), 0
    for frame in report.frames:
        before = len(report.problems)
        note = check_frame(frame, report.problems)
        if note is not None:
            report.notes.append(note)
            sizes.add(note.split(": ", 1)[1].split(" ", 1)[0])
        if len(report.problems) == before:
            ok += 1
    report.notes.append(f"{len(report.frames)} frame(s) checked, {ok} without problems; "
                        f"sizes (W x H): {', '.join(sorted(sizes)) or 'none'}")
    return report
