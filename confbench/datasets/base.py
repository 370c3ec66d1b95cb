"""Dataset registry and the adapter base class.

A dataset is a *layout description* plus a small adapter. An adapter knows
how to discover the frames under a root folder (sorted, checked) and how to
report every problem of a layout at once.

    from confbench.datasets import get_dataset
    ds = get_dataset("kitti2015")
    frames = ds.frames("/data/kitti2015", split="training")
    report = ds.check("/data/kitti2015")      # CheckReport
"""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

from ..errors import DatasetError
from ..frame import Frame
from ..registry import Registry
from .check import CheckReport, deep_check

DATASETS = Registry("dataset", entry_point_group="confbench.datasets",
                    builtin_modules=[f"confbench.datasets.{m}" for m in
                                     ("kitti", "middlebury", "eth3d", "sceneflow", "sample", "generic")])


class DatasetAdapter:
    """Base class: subclasses set ``name``, ``description``, ``layout`` and implement ``discover``.

    ``discover(root, split)`` returns ``(frames, problems)``: frames sorted
    by frame id; problems a list of human-readable strings naming files (a
    left image without its right image or GT, ...). ``frames()`` raises
    :class:`DatasetError` listing the problems unless ``skip_missing``.
    """

    name: str = ""
    description: str = ""
    #: a short text describing the expected folder layout (shown by ``confbench datasets``)
    layout: str = ""
    #: whether ``root`` may be omitted (bundled datasets)
    needs_root: bool = True

    def discover(self, root: Optional[Path], split: Optional[str] = None):
        raise NotImplementedError

    def resolve(self, root=None) -> "DatasetAdapter":
        """The adapter that reads the layout at ``root``: ``self``, or for a family name
        (``kitti``, ``middlebury``) the member whose layout is found there."""
        return self

    def scan(self, root=None, split: Optional[str] = None):
        """``(frames sorted by id, problems)`` at ``root`` (checked to exist); never raises for
        incomplete frames: they are listed in ``problems`` for the caller to refuse or report."""
        frames, problems = self.discover(self._root(root), split)
        return sorted(frames, key=lambda f: f.frame_id), list(problems)

    def frames(self, root=None, split: Optional[str] = None, skip_missing: bool = False) -> List[Frame]:
        frames, problems = self.scan(root, split)
        if problems and not skip_missing:
            shown = "; ".join(problems[:5]) + (f"; ... ({len(problems)} problems)" if len(problems) > 5 else "")
            raise DatasetError(f"{self.name} at {root}: {shown} (use --skip-missing to evaluate the complete frames only)")
        if not frames:
            raise DatasetError(f"{self.name} at {root}: no frames found; expected layout: {self.layout}")
        return frames

    def check(self, root=None, split: Optional[str] = None, deep: bool = True) -> CheckReport:
        """Validate the layout; with ``deep`` also load every GT / mask / image header."""
        root = self._root(root)
        rep = CheckReport(self.name, str(root))
        try:
            frames, problems = self.discover(root, split)
        except DatasetError as exc:
            rep.problems.append(str(exc))
            return rep
        rep.frames = sorted(frames, key=lambda f: f.frame_id)
        rep.problems.extend(problems)
        if not frames and not problems:
            rep.problems.append(f"no frames found; expected layout: {self.layout}")
        if deep:
            deep_check(rep)
        return rep

    def _root(self, root) -> Optional[Path]:
        if root is None:
            if self.needs_root:
                raise DatasetError(f"dataset '{self.name}' needs --root (expected layout: {self.layout})")
            return None
        root = Path(root)
        if not root.is_dir():
            raise DatasetError(f"{self.name}: root folder {root} does not exist or is not a folder")
        return root


def report_missing(checks, problems: List[str]) -> bool:
    """Append the message of every ``(path, message)`` whose file is missing to ``problems``;
    True when one was (the frame is then left out, and the problem reported)."""
    missing = [msg for path, msg in checks if not Path(path).is_file()]
    problems.extend(missing)
    return bool(missing)


def register_dataset(cls):
    """Class decorator: instantiate the adapter and register it under ``cls.name``."""
    DATASETS.register(cls.name, cls(), description=cls.description)
    return cls


def get_dataset(name: str) -> DatasetAdapter:
    return DATASETS.get(name)


def dataset_names() -> list:
    return DATASETS.names()
