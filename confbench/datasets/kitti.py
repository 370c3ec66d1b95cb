"""KITTI 2012 and KITTI 2015 stereo adapters.

Layouts (``<root>`` may also be the split folder itself)::

    kitti2012: <root>/{training,testing}/colored_0/000000_10.png   left (image_0 if no colored_0)
                                         colored_1/000000_10.png   right (image_1)
                                         disp_occ/000000_10.png    GT, all pixels ("all")
                                         disp_noc/000000_10.png    GT, non-occluded ("noc" mask)
    kitti2015: <root>/{training,testing}/image_2, image_3, disp_occ_0, disp_noc_0, obj_map

Frame ids are the ``NNNNNN_10`` stems (KITTI evaluates the ``_10`` frames only).
GT is uint16 PNG, disparity = value / 256, 0 = no GT. The ``noc`` mask is
"valid in disp_noc" (MaskFile fmt ``kitti-valid``). A missing noc folder is not
a problem (many copies ship disp_occ only); a noc folder lacking a frame is.
The testing split has no GT; split ``None`` means ``training``.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Optional, Sequence

from ..errors import DatasetError
from ..frame import DispFile, Frame, MaskFile
from .base import DatasetAdapter, register_dataset

_ID = re.compile(r"^\d{6}_10$")


class _KittiBase(DatasetAdapter):
    left_dirs: Sequence[str] = ()
    right_dirs: Sequence[str] = ()
    gt_dir: str = ""
    noc_dir: str = ""
    extra_dirs: dict = {}

    def _split_dir(self, root: Path, split: str) -> Path:
        if (root / split).is_dir():
            return root / split
        if any((root / d).is_dir() for d in self.left_dirs) and (root.name == split or split == "training"):
            return root
        raise DatasetError(f"{self.name} at {root}: no '{split}' folder (expected layout: {self.layout})")

    @staticmethod
    def _first_dir(base: Path, names) -> Optional[str]:
        for n in names:
            if (base / n).is_dir():
                return n
        return None

    def discover(self, root: Path, split: Optional[str] = None):
        split = split or "training"
        if split not in ("training", "testing"):
            raise DatasetError(f"{self.name}: unknown split '{split}', expected 'training' or 'testing'")
        base = self._split_dir(root, split)
        rel = base.relative_to(root).as_posix()
        pre = "" if rel == "." else rel + "/"
        problems = []
        ldir = self._first_dir(base, self.left_dirs)
        if ldir is None:
            raise DatasetError(f"{self.name} at {root}: no left image folder {pre}{self.left_dirs[0]} "
                               f"(expected layout: {self.layout})")
        rdir = self._first_dir(base, self.right_dirs) or self.right_dirs[self.left_dirs.index(ldir)]
        has_gt_dir = (base / self.gt_dir).is_dir()
        has_noc_dir = (base / self.noc_dir).is_dir()
        ids = sorted(p.stem for p in (base / ldir).glob("*.png") if _ID.match(p.stem))
        if split == "training" and not has_gt_dir and ids:
            problems.append(f"{pre}{self.gt_dir}/ missing (training split needs ground truth)")
        frames = []
        for fid in ids:
            left = base / ldir / f"{fid}.png"
            right = base / rdir / f"{fid}.png"
            gt = base / self.gt_dir / f"{fid}.png"
            noc = base / self.noc_dir / f"{fid}.png"
            bad = False
            if not right.is_file():
                problems.append(f"{pre}{rdir}/{fid}.png missing (left image {pre}{ldir}/{fid}.png has no right image)")
                bad = True
            gtf = None
            if gt.is_file():
                gtf = DispFile(gt, fmt="kitti")
            elif split == "training":
                if has_gt_dir:  # (a missing GT folder is reported once above)
                    problems.append(f"{pre}{self.gt_dir}/{fid}.png missing (left image {pre}{ldir}/{fid}.png has no ground truth)")
                bad = True  # frames without GT only in the testing split
            masks = {}
            if noc.is_file():
                masks["noc"] = MaskFile(noc, fmt="kitti-valid")
            elif has_noc_dir and gtf is not None:
                problems.append(f"{pre}{self.noc_dir}/{fid}.png missing (frame {fid} has GT but no noc GT)")
                bad = True
            meta = {"split": split}
            for key, d in self.extra_dirs.items():
                p = base / d / f"{fid}.png"
                if p.is_file():
                    meta[key] = p
            if not bad:
                frames.append(Frame(self.name, fid, left, right, gt=gtf, masks=masks, meta=meta))
        # GT without a left image
        if has_gt_dir:
            known = set(ids)
            for p in sorted((base / self.gt_dir).glob("*.png")):
                if _ID.match(p.stem) and p.stem not in known:
                    problems.append(f"{pre}{self.gt_dir}/{p.name} has no left image ({pre}{ldir}/{p.name} missing)")
        return frames, problems


@register_dataset
class Kitti2012(_KittiBase):
    name = "kitti2012"
    description = "KITTI 2012 stereo (194 training frames, uint16 PNG GT /256)"
    layout = "<root>/training/{colored_0,colored_1,disp_occ,disp_noc}/NNNNNN_10.png"
    left_dirs = ("colored_0", "image_0")
    right_dirs = ("colored_1", "image_1")
    gt_dir = "disp_occ"
    noc_dir = "disp_noc"
    extra_dirs = {}


@register_dataset
class Kitti2015(_KittiBase):
    name = "kitti2015"
    description = "KITTI 2015 stereo (200 training frames, uint16 PNG GT /256)"
    layout = "<root>/training/{image_2,image_3,disp_occ_0,disp_noc_0[,obj_map]}/NNNNNN_10.png"
    left_dirs = ("image_2",)
    right_dirs = ("image_3",)
    gt_dir = "disp_occ_0"
    noc_dir = "disp_noc_0"
    extra_dirs = {"obj_map": "obj_map"}


@register_dataset
class KittiAuto(DatasetAdapter):
    """``kitti``: KITTI 2012 or 2015, told apart by the layout at the root."""

    name = "kitti"
    description = "KITTI 2012 or 2015, detected from the layout (colored_0/disp_occ vs image_2/disp_occ_0)"
    layout = "a KITTI 2012 or KITTI 2015 root (see kitti2012 / kitti2015)"

    def resolve(self, root=None) -> DatasetAdapter:
        from .base import get_dataset

        root = self._root(root)
        bases = [root] + [root / s for s in ("training", "testing") if (root / s).is_dir()]
        found = []
        for name in ("kitti2015", "kitti2012"):
            ad = get_dataset(name)
            if any(ad._first_dir(b, ad.left_dirs) or (b / ad.gt_dir).is_dir() for b in bases):
                found.append(ad)
        if not found:
            raise DatasetError(f"kitti at {root}: neither a KITTI 2015 (image_2, disp_occ_0) nor a KITTI 2012 "
                               f"(colored_0 or image_0, disp_occ) layout found there")
        if len(found) > 1:
            raise DatasetError(f"kitti at {root}: the folder holds both KITTI 2015 and KITTI 2012 layouts; "
                               f"pass --dataset kitti2015 or --dataset kitti2012")
        return found[0]

    def discover(self, root: Path, split: Optional[str] = None):
        return self.resolve(root).discover(root, split)
