"""SceneFlow / FlyingThings3D adapter (``sceneflow``); the layout is detected.

1. Flat sample layout::

       <root>/RGB_cleanpass/{left,right}/<id>.png     (RGB_finalpass if no cleanpass)
       <root>/disparity/{left,right}/<id>.pfm
       <root>/occlusion/{left,right}/<id>.png         (255 = occluded, 0 = visible)

2. Minimal layout: ``<root>/{left,right}/<id>.png`` + ``<root>/disparity/<id>.pfm``.
3. Official nesting: ``<root>/frames_cleanpass/<TRAIN|TEST>/<A|B|C>/<seq>/{left,right}/<n>.png``
   + ``<root>/disparity/<TRAIN|TEST>/<A|B|C>/<seq>/left/<n>.pfm`` (frames_finalpass
   if no cleanpass); frame id ``TEST/A/0000/0006``; ``split`` = ``"TRAIN"``/``"TEST"``/None.

GT is PFM (rows bottom-to-top in the file; positive pixels). The ``noc``
mask is ``occlusion/left`` == 0 (the left view's left border is 255 there,
as occlusion demands). ``gt_right`` = ``disparity/right`` when present.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from ..errors import DatasetError
from ..frame import DispFile, Frame, MaskFile
from .base import DatasetAdapter, register_dataset, report_missing


def _first(root: Path, names):
    for n in names:
        if (root / n).is_dir():
            return n
    return None


@register_dataset
class SceneFlow(DatasetAdapter):
    name = "sceneflow"
    description = "SceneFlow FlyingThings3D (PFM GT; flat sample, minimal or official nested layout)"
    layout = ("<root>/RGB_cleanpass/{left,right}/<id>.png + disparity/{left,right}/<id>.pfm [+ occlusion/left/<id>.png]"
              " | <root>/{left,right}/<id>.png + disparity/<id>.pfm"
              " | <root>/frames_cleanpass/TEST/A/0000/{left,right}/0006.png + disparity/TEST/A/0000/left/0006.pfm")

    def discover(self, root: Path, split: Optional[str] = None):
        official = _first(root, ("frames_cleanpass", "frames_finalpass"))
        if official:
            return self._official(root, official, split)
        flat = _first(root, ("RGB_cleanpass", "RGB_finalpass"))
        if flat:
            return self._pairs(root, f"{flat}/left", f"{flat}/right", "disparity/left", "disparity/right",
                               "occlusion/left")
        if (root / "left").is_dir():
            return self._pairs(root, "left", "right", "disparity", None, None)
        raise DatasetError(f"{self.name} at {root}: no SceneFlow layout found (expected: {self.layout})")

    def _pairs(self, root, ldir, rdir, gdir, grdir, occdir, fid_prefix="", rel_prefix=""):
        frames, problems = [], []
        for left in sorted((root / ldir).glob("*.png")):
            i = left.stem
            right, gt = root / rdir / f"{i}.png", root / gdir / f"{i}.pfm"
            where = f"left image {rel_prefix}{ldir}/{left.name}"
            if report_missing([(right, f"{rel_prefix}{rdir}/{i}.png missing ({where} has no right image)"),
                               (gt, f"{rel_prefix}{gdir}/{i}.pfm missing ({where} has no ground truth)")], problems):
                continue
            masks = {}
            if occdir and (root / occdir / f"{i}.png").is_file():
                masks["noc"] = MaskFile(root / occdir / f"{i}.png", (0,))
            gr = root / grdir / f"{i}.pfm" if grdir else None
            frames.append(Frame(self.name, fid_prefix + i, left, right, gt=DispFile(gt, fmt="pfm"),
                                gt_right=DispFile(gr, fmt="pfm") if gr is not None and gr.is_file() else None,
                                masks=masks, meta={"stem": i}))
        return frames, problems

    def _official(self, root: Path, frames_dir: str, split: Optional[str]):
        if split not in (None, "TRAIN", "TEST"):
            raise DatasetError(f"{self.name}: unknown split '{split}', expected TRAIN, TEST or none")
        frames, problems = [], []
        for sp in ([split] if split else ["TEST", "TRAIN"]):
            base = root / frames_dir / sp
            if not base.is_dir():
                continue
            for seq in sorted(p for p in base.glob("*/*") if p.is_dir()):
                rel = seq.relative_to(root / frames_dir).as_posix()  # TEST/A/0000
                f, p = self._pairs(root, f"{frames_dir}/{rel}/left", f"{frames_dir}/{rel}/right",
                                   f"disparity/{rel}/left", f"disparity/{rel}/right", None,
                                   fid_prefix=rel + "/")
                frames += f
                problems += p
        return frames, problems
