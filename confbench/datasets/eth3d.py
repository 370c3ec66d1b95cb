"""ETH3D low-res two-view adapter (``eth3d``).

Layout (``<root>`` holds both folders)::

    <root>/two_view_training/<scene>/im0.png, im1.png [, calib.txt]
    <root>/two_view_training_gt/<scene>/disp0GT.pfm [, mask0nocc.png]
    <root>/two_view_test/<scene>/im0.png, im1.png          (split "test", no GT)

Images are grayscale (replicated to RGB on load). GT PFM with +inf =
unknown; ``mask0nocc.png`` 255 = non-occluded -> mask ``noc``. Frame id =
scene name. ``split``: ``"training"`` (default) or ``"test"``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from ..errors import DatasetError
from ..frame import DispFile, Frame, MaskFile
from .base import DatasetAdapter, register_dataset, report_missing
from .middlebury import calib_meta


@register_dataset
class ETH3D(DatasetAdapter):
    name = "eth3d"
    description = "ETH3D low-res two-view stereo (grayscale, PFM GT)"
    layout = "<root>/two_view_training/<scene>/{im0.png,im1.png} + <root>/two_view_training_gt/<scene>/{disp0GT.pfm,mask0nocc.png}"

    def discover(self, root: Path, split: Optional[str] = None):
        split = split or "training"
        if split not in ("training", "test"):
            raise DatasetError(f"{self.name}: unknown split '{split}', expected 'training' or 'test'")
        img_dir = root / f"two_view_{split}"
        if not img_dir.is_dir():
            raise DatasetError(f"{self.name} at {root}: no two_view_{split}/ folder (expected layout: {self.layout})")
        gt_dir = root / "two_view_training_gt"
        frames, problems = [], []
        if split == "training" and not gt_dir.is_dir():
            problems.append("two_view_training_gt/ missing (training split needs ground truth)")
        for sd in sorted(p for p in img_dir.iterdir() if p.is_dir()):
            rel = f"two_view_{split}/{sd.name}"
            bad = report_missing([(sd / n, f"{rel}/{n} missing (scene {sd.name} has no {what})")
                                  for n, what in (("im0.png", "left image"), ("im1.png", "right image"))], problems)
            gt, masks = None, {}
            if split == "training":
                g = gt_dir / sd.name / "disp0GT.pfm"
                if g.is_file():
                    gt = DispFile(g, fmt="pfm")
                elif gt_dir.is_dir():
                    problems.append(f"two_view_training_gt/{sd.name}/disp0GT.pfm missing (scene {sd.name} has no ground truth)")
                    bad = True
                m = gt_dir / sd.name / "mask0nocc.png"
                if m.is_file():
                    masks["noc"] = MaskFile(m, (255,))
            ndisp, meta = calib_meta(sd / "calib.txt", problems, f"{rel}/calib.txt")
            meta.update(split=split, scene=sd.name)
            if not bad and (gt is not None or split == "test"):
                frames.append(Frame(self.name, sd.name, sd / "im0.png", sd / "im1.png", gt=gt,
                                    masks=masks, ndisp=ndisp, meta=meta))
        if split == "training" and gt_dir.is_dir():
            known = {f.frame_id for f in frames} | {p.name for p in img_dir.iterdir() if p.is_dir()}
            for gd in sorted(p for p in gt_dir.iterdir() if p.is_dir() and p.name not in known):
                problems.append(f"two_view_training_gt/{gd.name}/ has no images (two_view_training/{gd.name}/ missing)")
        return frames, problems
