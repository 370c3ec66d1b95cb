"""Relative depth read from files the user computed beforehand (any monocular network).

Layout: the naming rule of every per-frame file (:class:`~confbench.io.layout.FileLayout`):
``<root>/<frame_id>.<ext>`` (or ``<root>/<dataset>/<frame_id>.<ext>``), ``ext`` one of ``npy``,
``npz``, ``pfm``, ``png``, ``tiff``/``tif``; or a ``pattern`` such as ``"{id}_depth.png"`` /
``"{dataset}/{id}.npy"`` (``{frame_id}`` is an alias of ``{id}``; without a suffix, every known
suffix is tried); several matching files are refused (name the format or a pattern). Values are read raw
(float32; PNG/TIFF integer values unscaled — the scale does not matter, the
prior is affine-invariant); ``invalid`` marks a raw value as unknown (NaN).

``orientation`` declares what the file holds:

* ``"closer"`` (default): larger = closer (inverse depth, disparity, Depth
  Anything / MiDaS outputs): used as is;
* ``"farther"``: larger = farther (depth): converted to larger = closer by
  ``convert="negate"`` (default: −x, an exact order reversal that keeps the
  map affine in depth) or ``convert="inverse"`` (1/x, which makes a *metric*
  depth map proportional to disparity; non-positive values become NaN). Both
  preserve the ranking; DDCV is only affine-invariant, so for a metric depth
  map ``inverse`` is the faithful choice, for an affine-ambiguous depth
  (``a·depth + b``) neither is exact and ``negate`` avoids dividing by values
  near an arbitrary zero.

A file whose shape differs from the frame's raises :class:`InputError`
naming the file.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import ConfigError, FormatError, InputError, MissingInputError
from ..frame import Frame
from .base import RELDEPTH, RelDepthProvider

SUFFIXES = (".npy", ".npz", ".pfm", ".png", ".tiff", ".tif")
ORIENTATIONS = ("closer", "farther")
CONVERSIONS = ("negate", "inverse")


def read_reldepth_file(path, invalid: Optional[float] = None, colormap: Optional[str] = None) -> np.ndarray:
    """Read one relative-depth file as raw float32 (H, W) values (NaN where ``invalid`` or non-finite);
    ``colormap``: the file is an OpenCV colour map of uint8 values, decoded exactly to 0..255
    (:mod:`confbench.reldepth.colormap`)."""
    path = Path(path)
    suf = path.suffix.lower()
    if colormap:
        from ..io.png import imdecode_unchanged
        from .colormap import decode

        a = decode(imdecode_unchanged(path), colormap, path)
    elif suf in (".npy", ".npz"):
        from ..io.arrays import as_2d, read_array

        a = as_2d(path, read_array(path, keys=("depth", "reldepth", "disparity", "disp")))
    elif suf == ".pfm":
        from ..io.pfm import read_pfm

        a = read_pfm(path)
        if a.ndim != 2:
            raise FormatError(path, f"PFM has {a.shape[2]} channels, expected a single-channel relative depth map")
    elif suf in (".png", ".tiff", ".tif"):
        from ..io.png import imdecode_unchanged, single_channel

        a = single_channel(path, imdecode_unchanged(path), what="relative depth")
    else:
        raise FormatError(path, f"unknown relative-depth file suffix '{suf}', expected one of {', '.join(SUFFIXES)}")
    raw = np.asarray(a)
    out = raw.astype(np.float32)
    if invalid is not None:
        out[raw == invalid] = np.nan
    out[~np.isfinite(out)] = np.nan
    return out


def to_closer(values: np.ndarray, orientation: str, convert: str = "negate") -> np.ndarray:
    """Convert raw values of the given orientation to larger = closer (float32)."""
    if orientation == "closer":
        return values.astype(np.float32, copy=False)
    if convert == "negate":
        return (-values).astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(values > 0, 1.0 / values, np.nan)
    return out.astype(np.float32)


@RELDEPTH.register("files", description="priors precomputed by any monocular network, read from files")
class FilesRelDepth(RelDepthProvider):
    """Relative depth read from ``root`` (see the module docstring for layout and conventions)."""

    kind = "files"
    cacheable = False  # reading is as cheap as the cache

    def __init__(self, root, orientation: str = "closer", convert: str = "negate", fmt: str = "auto",
                 pattern: Optional[str] = None, invalid: Optional[float] = None, name: Optional[str] = None,
                 colormap: Optional[str] = None):
        if orientation not in ORIENTATIONS:
            raise ConfigError(f"relative-depth files: orientation must be one of {ORIENTATIONS}, got {orientation!r}")
        if convert not in CONVERSIONS:
            raise ConfigError(f"relative-depth files: convert must be one of {CONVERSIONS}, got {convert!r}")
        fmt = str(fmt).lower().lstrip(".")
        if fmt != "auto" and "." + fmt not in SUFFIXES:
            raise ConfigError(f"relative-depth files: fmt must be 'auto' or one of {[s[1:] for s in SUFFIXES]}, got {fmt!r}")
        self.root = Path(root).expanduser()
        if not self.root.is_dir():
            raise ConfigError(f"relative-depth files: root {self.root} does not exist or is not a folder")
        self.orientation, self.convert, self.fmt = orientation, convert, fmt
        self.pattern, self.invalid = pattern, invalid
        self.colormap = None
        if colormap:
            from .colormap import colormap_code

            colormap_code(colormap)  # an unknown name fails here, with the list
            self.colormap = str(colormap).strip().lower()
            if self.fmt == "auto":
                self.fmt = "png"
        self.name = name or f"files({self.root.name})"

    def params(self) -> dict:
        return {"root": str(self.root), "orientation": self.orientation, "convert": self.convert,
                "fmt": self.fmt, "pattern": self.pattern, "invalid": self.invalid, "colormap": self.colormap}

    def find(self, frame: Frame) -> Path:
        """The frame's file, by the one naming rule of confbench's per-frame files
        (:class:`~confbench.io.layout.FileLayout`: several matches are refused, never picked)."""
        from ..errors import AmbiguousInputError, InputError
        from ..io.layout import FileLayout

        fmt = {"tif": "tiff"}.get(self.fmt, self.fmt)
        layout = FileLayout(self.root, fmt=fmt, pattern=self.pattern, kind="relative depth")
        try:
            return layout.find(frame)
        except AmbiguousInputError:
            raise
        except InputError as exc:
            raise MissingInputError(self.name, "reldepth", str(exc)) from None

    def data_files(self, frame: Frame) -> dict:
        """The file this prior reads for ``frame``: its content is part of the results' keys."""
        return {"reldepth": self.find(frame)}

    def compute(self, frame, left_image, gt):
        path = self.find(frame)
        raw = read_reldepth_file(path, self.invalid, self.colormap)
        shape = tuple(np.shape(left_image)[:2]) if left_image is not None else (
            tuple(np.shape(gt)) if gt is not None else None)
        if shape is not None and raw.shape != shape:
            raise InputError(f"{path}: relative depth has shape {raw.shape[0]}x{raw.shape[1]}, expected "
                             f"{shape[0]}x{shape[1]} (the size of frame {frame.frame_id}); resize it to the image size")
        return to_closer(raw, self.orientation, self.convert)

    def describe(self) -> dict:
        d = super().describe()
        d["root"] = str(self.root)
        if self.colormap:
            from .colormap import ambiguity

            groups = ambiguity(self.colormap)
            d["decoding"] = (f"OpenCV colour map '{self.colormap}' inverted exactly to 0..255" + (
                f"; values {', '.join('/'.join(map(str, g)) for g in groups)} share a colour and decode to their "
                f"mean (error <= 0.5 / 255)" if groups else ""))
        return d
