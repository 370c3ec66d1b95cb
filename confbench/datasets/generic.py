"""Generic adapters: ``tartanair`` and ``folder`` (a layout described as data).

``tartanair``: ``<root>/.../<seq>/<NNNNNN>_left.png, <NNNNNN>_right.png,
<NNNNNN>_left_disp.npy`` (float32 disparity in pixels), found recursively;
frame id = ``<seq path>/<NNNNNN>`` relative to ``<root>``.

``folder``: the user describes the layout with patterns holding ``{id}``
(which may span sub-folders)::

    # <root>/confbench-dataset.toml (or .json), or FolderLayout(...) in Python
    left = "left/{id}.png"
    right = "right/{id}.png"
    gt = "gt/{id}.png"              # optional (frames without GT are then allowed)
    gt_fmt = "png"                  # read_disparity fmt; default "auto"
    gt_scale = 256.0
    gt_invalid = 0                  # optional raw invalid value
    gt_negate = false
    ndisp = 192                     # optional
    [masks.noc]                     # optional masks
    pattern = "noc/{id}.png"
    true_values = [255]
    fmt = "png"

Frames are the ids matched by the ``left`` pattern. Use
``FolderDataset(FolderLayout(...))`` directly, or the registered ``folder``
adapter, which reads the layout file from ``<root>``.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from ..errors import ConfigError, DatasetError
from ..frame import DispFile, Frame, MaskFile
from .base import DatasetAdapter, register_dataset, report_missing

LAYOUT_FILES = ("confbench-dataset.toml", "confbench-dataset.json")


@register_dataset
class TartanAir(DatasetAdapter):
    name = "tartanair"
    description = "TartanAir stereo frames with dense .npy disparity"
    layout = "<root>/.../<seq>/{NNNNNN_left.png,NNNNNN_right.png,NNNNNN_left_disp.npy}"

    def discover(self, root: Path, split: Optional[str] = None):
        frames, problems = [], []
        for left in sorted(root.rglob("*_left.png")):
            stem = left.name[: -len("_left.png")]
            d = left.parent
            rel = d.relative_to(root).as_posix()
            pre = "" if rel == "." else rel + "/"
            right, disp = d / f"{stem}_right.png", d / f"{stem}_left_disp.npy"
            if not report_missing([(right, f"{pre}{stem}_right.png missing (left image {pre}{left.name} has no right image)"),
                                   (disp, f"{pre}{stem}_left_disp.npy missing (left image {pre}{left.name} has no ground truth)")],
                                  problems):
                frames.append(Frame(self.name, pre + stem, left, right, gt=DispFile(disp, fmt="npy"),
                                    meta={"sequence": rel}))
        return sorted(frames, key=lambda f: f.frame_id), problems


@dataclass(frozen=True)
class FolderLayout:
    """A user-described layout: patterns relative to the root, ``{id}`` = frame id."""

    left: Optional[str] = None
    right: Optional[str] = None
    gt: Optional[str] = None
    gt_fmt: str = "auto"
    gt_scale: float = 1.0
    gt_invalid: Optional[float] = None
    gt_negate: bool = False
    ndisp: Optional[int] = None
    #: mask name -> (pattern, true_values, fmt)
    masks: Dict[str, Tuple[str, Tuple[int, ...], str]] = field(default_factory=dict)
    name: str = "folder"
    #: for a one-frame folder whose file names hold no id (e.g. the KITTI devkit sample's
    #: image.png / disp_gt.png): the id of that frame; patterns then need no {id}
    frame_id: Optional[str] = None

    @classmethod
    def from_dict(cls, d: dict, source: str = "layout") -> "FolderLayout":
        d = dict(d)
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(f"{source}: unknown key(s) {unknown}; known: {sorted(known)}")
        if "left" not in d and "gt" not in d:
            raise ConfigError(f"{source}: a 'left' pattern (e.g. \"left/{{id}}.png\") or, for data without "
                              f"images, a 'gt' pattern is required")
        masks = {}
        for mname, m in (d.pop("masks", None) or {}).items():
            if isinstance(m, str):
                m = {"pattern": m}
            try:
                masks[mname] = (m["pattern"], tuple(int(v) for v in m.get("true_values", (255,))), m.get("fmt", "png"))
            except (KeyError, TypeError, ValueError) as exc:
                raise ConfigError(f"{source}: mask '{mname}' needs pattern [, true_values, fmt] ({exc})") from None
        out = cls(masks=masks, **d)
        for key in ("left", "right", "gt"):
            pat = getattr(out, key)
            if pat is not None and "{id}" not in pat and out.frame_id is None:
                raise ConfigError(f"{source}: pattern {key}='{pat}' has no {{id}} placeholder")
        return out

    @classmethod
    def from_file(cls, path) -> "FolderLayout":
        path = Path(path)
        try:
            text = path.read_text()
            if path.suffix == ".json":
                d = json.loads(text)
            else:
                from .._toml import tomllib

                d = tomllib.loads(text)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{path}: cannot read the layout ({exc})") from None
        return cls.from_dict(d, str(path))


def _pattern_regex(pattern: str):
    head, _, tail = pattern.partition("{id}")
    return re.compile("^" + re.escape(head) + r"(?P<id>.+?)" + re.escape(tail) + "$"), head


def match_ids(root: Path, pattern: str) -> List[str]:
    """The ids for which ``root/pattern`` names an existing file, sorted."""
    rx, head = _pattern_regex(pattern)
    base = root / head[: head.rfind("/") + 1] if "/" in head else root
    if not base.is_dir():
        return []
    ids = set()
    for p in base.rglob("*"):
        if p.is_file():
            m = rx.match(p.relative_to(root).as_posix())
            if m:
                ids.add(m.group("id"))
    return sorted(ids)


class FolderDataset(DatasetAdapter):
    """An adapter built from a :class:`FolderLayout` (or from ``<root>/confbench-dataset.toml``)."""

    name = "folder"
    description = "any folder layout described by left/right/gt patterns with {id} (confbench-dataset.toml)"
    layout = "patterns such as left='left/{id}.png', right='right/{id}.png', gt='gt/{id}.pfm' in <root>/confbench-dataset.toml"

    def __init__(self, spec: Optional[FolderLayout] = None):
        self.spec = spec
        if spec is not None:
            self.name = spec.name

    def _spec(self, root: Path) -> FolderLayout:
        if self.spec is not None:
            return self.spec
        for fn in LAYOUT_FILES:
            if (root / fn).is_file():
                return FolderLayout.from_file(root / fn)
        raise DatasetError(f"{self.name} at {root}: no layout given and no {' or '.join(LAYOUT_FILES)} in the root")

    def discover(self, root: Path, split: Optional[str] = None):
        s = self._spec(root)
        frames, problems = [], []
        key = s.left or s.gt
        if s.frame_id is not None and "{id}" not in key:
            ids = [s.frame_id] if (root / key).is_file() else []
            if not ids:
                problems.append(f"{key} missing (the one frame '{s.frame_id}' of this layout)")
        else:
            ids = match_ids(root, key)
        for fid in ids:
            left = root / s.left.format(id=fid) if s.left else None
            right = root / s.right.format(id=fid) if s.right else None
            bad = False
            if right is not None and not right.is_file():
                problems.append(f"{s.right.format(id=fid)} missing (left image {key.format(id=fid)} has no right image)")
                bad = True
            gt = None
            if s.gt:
                g = root / s.gt.format(id=fid)
                if g.is_file():
                    gt = DispFile(g, fmt=s.gt_fmt, scale=s.gt_scale, invalid=s.gt_invalid, negate=s.gt_negate)
                else:
                    problems.append(f"{s.gt.format(id=fid)} missing (left image {key.format(id=fid)} has no ground truth)")
                    bad = True
            masks = {}
            for mname, (pat, tv, mfmt) in sorted(s.masks.items()):
                mp = root / pat.format(id=fid)
                if mp.is_file():
                    masks[mname] = MaskFile(mp, tv, mfmt)
                else:
                    problems.append(f"{pat.format(id=fid)} missing (frame {fid} has no '{mname}' mask)")
                    bad = True
            if not bad:
                frames.append(Frame(self.name, fid, left, right, gt=gt, masks=masks, ndisp=s.ndisp))
        return frames, problems


register_dataset(FolderDataset)
