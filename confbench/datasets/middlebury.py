"""Middlebury adapters: MiddEval3 (``middlebury``) and the 2001-2006 sets (``middlebury-legacy``).

``middlebury`` (MiddEval3)::

    <root>/MiddEval3/training{Q,H,F}/<Scene>/im0.png, im1.png, disp0GT.pfm
                                            [mask0nocc.png, calib.txt, disp1GT.pfm]

``<root>`` may be the folder holding ``MiddEval3/``, ``MiddEval3`` itself or one
``training{Q,H,F}`` folder. ``split`` = ``"Q"``, ``"H"``, ``"F"`` (or
``"trainingQ"``...) or ``None`` = every resolution present. Frame ids: the
scene name (``Motorcycle``) when one resolution is discovered, else
``<res>/<Scene>`` (``Q/Motorcycle``); ``meta["resolution"]`` always holds it.
GT: PFM, +inf = unknown. ``mask0nocc.png``: 255 non-occluded, 128 occluded, 0
unknown -> mask ``noc`` = 255. ``calib.txt`` gives ``ndisp`` (and vmin/vmax
in meta). Missing mask/calib is fine; a scene without disp0GT.pfm is a problem.

``middlebury-legacy``: scene folders anywhere up to two levels below ``<root>``:

* 2001/2003 ("v2"): ``<scene>/imL.png, imR.png, groundtruth.png, info.txt``
  [``nonocc.png, all.png, disc.png``]. ``info.txt``: line 1 = GT scale
  (disparity = value / scale; 16 tsukuba, 8 venus, 4 teddy/cones), line 2 =
  number of disparity levels (-> ``ndisp``). GT 0 = unknown. Masks (all 255 =
  True): ``noc`` = nonocc.png (non-occluded, inside the evaluated region),
  ``all`` = all.png (the evaluated region: the official border is excluded, so
  it replaces the implicit "valid GT" mask), ``disc`` = disc.png 255 (near
  depth discontinuities; 128 there = other non-occluded pixels).
* 2005/2006: ``<scene>/view1.png, view5.png, disp1.png`` [``disp5.png``,
  ``drange.txt``]; disparity = value / f with f = 1 (full size, width > 1000),
  2 (half, width > 540) or 3 (third), from the left image's width; 0 = unknown.
  ``drange.txt`` ``dmax`` -> ``ndisp``.

Frame ids: the scene folder relative to ``<root>`` (``v2/tsukuba`` or
``tsukuba``). ``split``: ``"2001-2003"`` (or ``"v2"``), ``"2005-2006"``, or None = both.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from ..errors import DatasetError
from ..frame import DispFile, Frame, MaskFile
from .base import DatasetAdapter, register_dataset, report_missing

RESOLUTIONS = ("Q", "H", "F")
#: GT scale of the classic scenes, used when info.txt is absent
V2_SCALES = {"tsukuba": 16, "venus": 8, "teddy": 4, "cones": 4}


def parse_calib(path: Path) -> Dict[str, str]:
    """``key=value`` lines of a MiddEval3/ETH3D calib.txt (ValueError on a malformed line)."""
    out = {}
    for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        if "=" not in line:
            raise ValueError(f"line {n} '{line[:40]}' is not key=value")
        k, v = line.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def calib_meta(path: Path, problems: List[str], rel: str) -> Tuple[Optional[int], dict]:
    """(ndisp, meta) from a calib.txt; a malformed file appends a problem."""
    if not path.is_file():
        return None, {}
    try:
        c = parse_calib(path)
        ndisp = int(float(c["ndisp"])) if "ndisp" in c else None
        meta = {"calib": path}
        for k in ("vmin", "vmax", "doffs", "baseline", "width", "height"):
            if k in c:
                meta[k] = float(c[k])
        return ndisp, meta
    except (OSError, ValueError) as exc:
        problems.append(f"{rel}: malformed calib.txt ({exc})")
        return None, {}


def _rel(p: Path, root: Path) -> str:
    try:
        return p.relative_to(root).as_posix()
    except ValueError:
        return str(p)


@register_dataset
class MiddEval3(DatasetAdapter):
    name = "middlebury"
    description = "Middlebury 2014 MiddEval3 training (Q/H/F), PFM GT"
    layout = "<root>/MiddEval3/training{Q,H,F}/<Scene>/{im0.png,im1.png,disp0GT.pfm[,mask0nocc.png,calib.txt]}"

    def _res_dirs(self, root: Path, split: Optional[str]):
        want = RESOLUTIONS
        if split is not None:
            s = split[len("training"):] if split.startswith("training") else split
            if s not in RESOLUTIONS:
                raise DatasetError(f"{self.name}: unknown split '{split}', expected Q, H, F (or trainingQ/H/F)")
            want = (s,)
        m = re.fullmatch(r"training([QHF])", root.name)
        if m:
            return [(m.group(1), root)] if m.group(1) in want else []
        for base in (root / "MiddEval3", root):
            found = [(r, base / f"training{r}") for r in want if (base / f"training{r}").is_dir()]
            if found:
                return found
        return []

    def resolve(self, root=None) -> DatasetAdapter:
        """MiddEval3 itself, or ``middlebury-legacy`` when ``root`` holds 2001–2006 scenes instead."""
        from .base import get_dataset

        root = self._root(root)
        if not self._res_dirs(root, None):
            legacy = get_dataset("middlebury-legacy")
            if legacy._scene_dirs(root):
                return legacy
        return self

    def discover(self, root: Path, split: Optional[str] = None):
        dirs = self._res_dirs(root, split)
        if not dirs:
            raise DatasetError(f"{self.name} at {root}: no training{{Q,H,F}} folder"
                               f"{' for split ' + split if split else ''} (expected layout: {self.layout})")
        scenes = []
        for res, d in dirs:
            for sd in sorted(p for p in d.iterdir() if p.is_dir()):
                if (sd / "im0.png").is_file() or (sd / "disp0GT.pfm").is_file() or (sd / "im1.png").is_file():
                    scenes.append((res, sd))
        multi = len({res for res, _ in scenes}) > 1
        frames, problems = [], []
        for res, sd in scenes:
            rel = _rel(sd, root)
            if report_missing([(sd / n, f"{rel}/{n} missing (scene {rel} has no {what})") for n, what in
                               (("im0.png", "left image"), ("im1.png", "right image"), ("disp0GT.pfm", "ground truth"))],
                              problems):
                continue
            masks = {}
            if (sd / "mask0nocc.png").is_file():
                masks["noc"] = MaskFile(sd / "mask0nocc.png", (255,))
            ndisp, meta = calib_meta(sd / "calib.txt", problems, f"{rel}/calib.txt")
            meta.update(resolution=res, scene=sd.name)
            if (sd / "mask1nocc.png").is_file():
                meta["mask1nocc"] = sd / "mask1nocc.png"
            gt_right = DispFile(sd / "disp1GT.pfm", fmt="pfm") if (sd / "disp1GT.pfm").is_file() else None
            fid = f"{res}/{sd.name}" if multi else sd.name
            frames.append(Frame(self.name, fid, sd / "im0.png", sd / "im1.png",
                                gt=DispFile(sd / "disp0GT.pfm", fmt="pfm"), gt_right=gt_right,
                                masks=masks, ndisp=ndisp, meta=meta))
        return sorted(frames, key=lambda f: f.frame_id), problems


def _read_lines(path: Path) -> List[str]:
    return [ln.strip() for ln in path.read_text(errors="replace").splitlines() if ln.strip()]


def _scale_2005(left: Path) -> Optional[int]:
    from ..io.images import _png_size

    hw = _png_size(left)
    if hw is None:
        return None
    w = hw[1]
    return 1 if w > 1000 else 2 if w > 540 else 3


@register_dataset
class MiddleburyLegacy(DatasetAdapter):
    name = "middlebury-legacy"
    description = "Middlebury 2001/2003 (v2: tsukuba, venus, teddy, cones) and 2005/2006 scenes"
    layout = ("<root>/[...]/<scene>/{imL.png,imR.png,groundtruth.png,info.txt[,nonocc.png,all.png,disc.png]} "
              "or <scene>/{view1.png,view5.png,disp1.png[,disp5.png,drange.txt]}")

    def _scene_dirs(self, root: Path):
        out = []
        level = [root]
        for _ in range(3):
            nxt = []
            for d in level:
                if (d / "imL.png").is_file() or (d / "groundtruth.png").is_file():
                    out.append(("2001-2003", d))
                elif (d / "view1.png").is_file() or (d / "disp1.png").is_file():
                    out.append(("2005-2006", d))
                else:
                    nxt.extend(sorted(p for p in d.iterdir() if p.is_dir() and not p.name.startswith(".")))
            level = nxt
        return out

    def discover(self, root: Path, split: Optional[str] = None):
        if split not in (None, "2001-2003", "v2", "2005-2006"):
            raise DatasetError(f"{self.name}: unknown split '{split}', expected '2001-2003' (or 'v2') or '2005-2006'")
        want = {"v2": "2001-2003"}.get(split, split)
        frames, problems = [], []
        for kind, sd in self._scene_dirs(root):
            if want and kind != want:
                continue
            rel = _rel(sd, root)
            fid = sd.name if rel == "." else rel
            f = self._v2(sd, fid, rel, problems) if kind == "2001-2003" else self._y2005(sd, fid, rel, problems)
            if f is not None:
                frames.append(f)
        return sorted(frames, key=lambda f: f.frame_id), problems

    def _v2(self, sd: Path, fid: str, rel: str, problems: List[str]) -> Optional[Frame]:
        bad = False
        for need, what in (("imL.png", "left image"), ("imR.png", "right image"), ("groundtruth.png", "ground truth")):
            if not (sd / need).is_file():
                problems.append(f"{rel}/{need} missing (scene {rel} has no {what})")
                bad = True
        scale, ndisp, src = None, None, "info.txt"
        info = sd / "info.txt"
        if info.is_file():
            try:
                lines = _read_lines(info)
                scale = float(lines[0])
                ndisp = int(float(lines[1])) if len(lines) > 1 else None
                if not scale > 0:
                    raise ValueError(f"scale {scale} is not positive")
            except (OSError, ValueError, IndexError) as exc:
                problems.append(f"{rel}/info.txt malformed ({exc}); expected line 1 = GT scale, line 2 = max disparity")
                bad = True
        elif sd.name.lower() in V2_SCALES:
            scale, src = V2_SCALES[sd.name.lower()], "known default (info.txt missing)"
        else:
            problems.append(f"{rel}/info.txt missing (the GT scale of scene {rel} is unknown)")
            bad = True
        if bad:
            return None
        masks = {}
        for name, fn in (("noc", "nonocc.png"), ("all", "all.png"), ("disc", "disc.png")):
            if (sd / fn).is_file():
                masks[name] = MaskFile(sd / fn, (255,))
        return Frame(self.name, fid, sd / "imL.png", sd / "imR.png",
                     gt=DispFile(sd / "groundtruth.png", fmt="png", scale=scale), masks=masks, ndisp=ndisp,
                     meta={"layout": "2001-2003", "scale": scale, "scale_source": src, "scene": sd.name})

    def _y2005(self, sd: Path, fid: str, rel: str, problems: List[str]) -> Optional[Frame]:
        if report_missing([(sd / n, f"{rel}/{n} missing (scene {rel} has no {what})") for n, what in
                           (("view1.png", "left image"), ("view5.png", "right image"), ("disp1.png", "ground truth"))],
                          problems):
            return None
        scale = _scale_2005(sd / "view1.png")
        if scale is None:
            problems.append(f"{rel}/view1.png: not a readable PNG (its width sets the GT scale)")
            return None
        ndisp, meta = None, {"layout": "2005-2006", "scale": scale, "scene": sd.name}
        dr = sd / "drange.txt"
        if dr.is_file():
            try:
                kv = dict(ln.split("=", 1) for ln in _read_lines(dr))
                meta["drange"] = (float(kv["dmin"]), float(kv["dmax"]))
                ndisp = int(float(kv["dmax"]))
            except (OSError, ValueError, KeyError) as exc:
                problems.append(f"{rel}/drange.txt malformed ({exc}); expected dmin=..., dmax=...")
        gt_right = DispFile(sd / "disp5.png", fmt="png", scale=scale) if (sd / "disp5.png").is_file() else None
        return Frame(self.name, fid, sd / "view1.png", sd / "view5.png",
                     gt=DispFile(sd / "disp1.png", fmt="png", scale=scale), gt_right=gt_right,
                     ndisp=ndisp, meta=meta)
