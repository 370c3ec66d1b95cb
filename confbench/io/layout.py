"""The one naming rule of every per-frame file a user brings (predicted disparity, relative depth,
confidence, SEDNet's maps): :class:`FileLayout` finds a frame's file and decodes it.

:class:`FileLayout` finds the file of a frame under a root folder, trying, in
order (``frame_id`` may contain ``/``; ``scene`` = its last component):

1. ``pattern`` if given (e.g. ``"{id}_pred.png"``; placeholders ``{id}`` (alias ``{frame_id}``),
   ``{dataset}`` (the adapter: kitti2015, middlebury, ...); without a suffix every suffix of the
   format is tried),
   ``{scene}``, ``{res}``) -- it then replaces every other naming;
2. ``<root>/<frame_id>.{pfm,png,npy,npz,tif,tiff}``, then ``<root>/<dataset>/<frame_id>.{...}``;
3. KITTI submissions: ``<root>/disp_0/<frame_id>.png``;
4. MiddEval3 submissions: ``<root>/[training<res>/]<scene>/disp0<NAME>.pfm``,
   which must match exactly one file (``name`` picks ``disp0<name>.pfm``;
   sparse ``disp0<NAME>_s.pfm`` files are ignored unless ``sparse=True``);
5. ETH3D submissions: ``<root>/low_res_two_view/<scene>.pfm``;
6. ``<root>/<scene>.{...}`` when the id has a prefix (IGEV demo ``<scene>.npy``);
7. Un-ViTAStereo: ``<root>/<scene>/saved/<name>/disp0.npy`` and
   ``<root>/saved/<name>/disp/<frame_id>.npy`` (exactly one ``<name>``).

An explicit ``fmt`` keeps only the candidates with that format's suffixes. When several
candidates exist, :meth:`FileLayout.find` refuses and lists them (it never picks one). This is the
one naming rule of every per-frame file confbench reads: predictions (``files`` inputs),
precomputed confidences, SEDNet's maps and relative-depth priors (``files:``); folder datasets
(:mod:`confbench.datasets.generic`) use the same ``{id}`` placeholder to list their frames.
Disparity kinds (``"disparity"``, ``"right disparity"``) are decoded with
:func:`~confbench.io.disparity.read_disparity` (positive pixels, NaN invalid);
other kinds (``"relative depth"``, ``"confidence"``) keep every finite value
(0 and negatives included), only raw ``invalid`` and non-finite become NaN.
"""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional, Sequence

import numpy as np

from ..errors import AmbiguousInputError, ConfigError, InputError
from .disparity import FORMAT_SUFFIXES, decode_disparity, decode_raw

SUFFIXES = (".pfm", ".png", ".npy", ".npz", ".tif", ".tiff")
DISPARITY_KINDS = ("disparity", "right disparity")


def hw(shape) -> str:
    """``HxW`` of a shape, for messages."""
    return f"{shape[0]}x{shape[1]}"


def _raw_beside_colour_image(hits: List[Path]) -> Optional[Path]:
    """Of two candidates, the raw map when the other is a colour-mapped 8-bit PNG (IGEV's demo
    writes a jet PNG beside the .npy); None otherwise (the candidates stay ambiguous)."""
    if len(hits) != 2:
        return None
    png = [p for p in hits if p.suffix.lower() == ".png"]
    raw = [p for p in hits if p.suffix.lower() in (".npy", ".npz", ".pfm")]
    if len(png) != 1 or len(raw) != 1:
        return None
    import cv2

    img = cv2.imread(str(png[0]), cv2.IMREAD_UNCHANGED)
    colour = img is not None and img.ndim == 3 and img.dtype == np.uint8 and \
        not ((img[..., 0] == img[..., 1]).all() and (img[..., 1] == img[..., 2]).all())
    return raw[0] if colour else None


class FileLayout:
    """Finds per-frame maps a user brought under a root folder (see the module docstring)."""

    def __init__(self, root, *, fmt: str = "auto", scale: float = 1.0, invalid=None, negate: bool = False,
                 pattern: Optional[str] = None, kind: str = "disparity", name: Optional[str] = None,
                 sparse: bool = False):
        self.root = Path(root)
        if fmt not in FORMAT_SUFFIXES:
            from difflib import get_close_matches

            near = get_close_matches(str(fmt), list(FORMAT_SUFFIXES), n=1)
            raise ConfigError(f"{kind} under {self.root}: fmt={fmt!r} is not a format"
                              + (f"; did you mean fmt={near[0]}?" if near else "")
                              + f" (known: {', '.join(FORMAT_SUFFIXES)})")
        self.fmt, self.scale, self.invalid, self.negate = fmt, scale, invalid, negate
        self.pattern, self.kind, self.name, self.sparse = pattern, kind, name, sparse
        #: what :meth:`find` decided for the user, in words (said once per run)
        self.notes: set = set()
        self._suffixes = FORMAT_SUFFIXES.get(fmt, SUFFIXES)

    # -- naming -------------------------------------------------------------------------
    @staticmethod
    def _parts(frame):
        fid = frame.frame_id
        scene = fid.rsplit("/", 1)[-1]
        res = frame.meta.get("resolution") if isinstance(frame.meta, dict) else None
        return fid, scene, res

    def _ok(self, p: Path) -> bool:
        return p.suffix.lower() in self._suffixes

    def _middlebury(self, folder: Path) -> List[Path]:
        """disp0<NAME>.pfm files in ``folder`` (sparse ones only if asked)."""
        if self.name is not None:
            return [folder / f"disp0{self.name}{'_s' if self.sparse else ''}.pfm"]
        if not folder.is_dir():
            return [folder / "disp0*.pfm"]
        hits = sorted(p for p in folder.glob("disp0*.pfm")
                      if p.name not in ("disp0GT.pfm",) and (self.sparse == p.stem.endswith("_s")))
        return hits or [folder / "disp0*.pfm"]

    def candidates(self, frame) -> List[Path]:
        """Ordered paths tried for ``frame`` (glob-like entries with ``*`` stand for 'no match')."""
        fid, scene, res = self._parts(frame)
        adapter = frame.meta.get("adapter_dataset", frame.dataset) if isinstance(frame.meta, dict) else frame.dataset
        r = self.root
        if self.pattern:
            try:
                rel = self.pattern.format(id=fid, frame_id=fid, scene=scene, res=res or "", dataset=adapter)
            except (KeyError, IndexError, ValueError) as exc:
                raise ConfigError(f"{self.kind} under {self.root}: pattern {self.pattern!r} has an unknown "
                                  f"placeholder or brace ({exc}); placeholders: {{id}} (alias {{frame_id}}), "
                                  f"{{scene}}, {{res}}, {{dataset}}") from None
            if Path(rel).suffix.lower() in SUFFIXES:
                return [r / rel]
            return [r / (rel + s) for s in self._suffixes]    # no suffix: every one the format allows
        out: List[Path] = [r / f"{fid}{s}" for s in SUFFIXES]
        out += [r / adapter / f"{fid}{s}" for s in SUFFIXES]   # a folder per dataset
        out.append(r / "disp_0" / f"{fid}.png")
        folders = [r / fid]
        if scene != fid:
            folders.append(r / scene)
        if res:
            folders.append(r / f"training{res}" / scene)
        for fo in folders:
            out += self._middlebury(fo)
        out.append(r / "low_res_two_view" / f"{scene}.pfm")
        if scene != fid:
            out += [r / f"{scene}{s}" for s in SUFFIXES]
        for fo in folders[:2]:
            out += self._glob_one(fo / "saved", "disp0.npy")
        out += self._glob_one(r / "saved", f"disp/{fid}.npy")
        seen, uniq = set(), []
        for p in out:
            if p not in seen and self._ok(p):
                seen.add(p)
                uniq.append(p)
        return uniq

    @staticmethod
    def _glob_one(base: Path, tail: str) -> List[Path]:
        if not base.is_dir():
            return [base / "*" / tail]
        hits = sorted(d / tail for d in base.iterdir() if (d / tail).is_file())
        return hits or [base / "*" / tail]

    def find(self, frame) -> Path:
        """The file for ``frame``; InputError naming the root, the frame and every path tried."""
        cands = self.candidates(frame)
        hits = [p for p in cands if "*" not in p.name and "*" not in str(p.parent) and p.is_file()]
        if not hits:
            tried = ", ".join(str(p) for p in cands)
            raise InputError(f"no {self.kind} file for frame {frame.frame_id} under {self.root} (tried: {tried})")
        raw = _raw_beside_colour_image(hits)
        if raw is not None:
            self.notes.add(f"{self.kind} files under {self.root}: the raw {raw.suffix} maps are read, not the "
                           f"colour-mapped visualisations beside them (e.g. {frame.frame_id})")
            return raw
        if len(hits) > 1:
            # never pick one silently (a folder with <id>.npy and a colour-mapped <id>.png, two
            # MiddEval3 results, two Un-ViTAStereo runs): the user says which
            fix = ("pass pattern=... (or name=... for MiddEval3 disp0<NAME>.pfm)" if self.fmt != "auto" else
                   "pass a format (fmt=npy / pfm / png / kitti, or :fmt=... on --pred) or pattern=...")
            raise AmbiguousInputError(f"{len(hits)} {self.kind} files match frame {frame.frame_id} under "
                                      f"{self.root}: {', '.join(str(p) for p in hits)}; {fix} to pick one", hits)
        first = hits[0]
        return first

    # -- loading ------------------------------------------------------------------------
    def read(self, path: Path) -> np.ndarray:
        """Decode one file with this layout's format options (float32 (H, W), NaN invalid)."""
        return self.read_checked(path)[0]

    def read_checked(self, path: Path):
        """:meth:`read` and what decoding saw: ``{"negative_share": ...}`` for disparity kinds
        (the share of valid values that were negative, now NaN; see :mod:`confbench.run.sanity`)."""
        if self.kind in DISPARITY_KINDS:
            d, neg = decode_disparity(path, fmt=self.fmt, scale=self.scale, invalid=self.invalid, negate=self.negate)
            return d, {"negative_share": neg}
        return self._read_other(path), {}

    def _read_other(self, path: Path) -> np.ndarray:
        d = decode_raw(path, self.fmt, self.scale, self.invalid, zero_invalid=False)
        if self.negate:
            np.negative(d, out=d)
        d[~np.isfinite(d)] = np.nan
        return d

    def load(self, frame, shape: Optional[Sequence[int]] = None) -> np.ndarray:
        """float32 (H, W) map of ``frame``; a shape differing from ``shape`` -> InputError."""
        path = self.find(frame)
        d = self.read(path)
        if shape is not None and tuple(d.shape) != tuple(shape)[:2]:
            what = "prediction" if self.kind == "disparity" else self.kind
            raise InputError(f"{path}: {what} is {hw(d.shape)} but frame {frame.frame_id} is {hw(shape)}")
        return d
