"""Plain data records that flow through confbench.

Conventions everywhere in confbench:

* disparity maps are ``float32`` arrays of shape (H, W), in pixels of the
  frame's resolution, positive, with ``NaN`` for invalid / unknown;
* images are ``uint8`` arrays of shape (H, W, 3) in **RGB** order (grayscale
  sources are replicated to three channels);
* masks are ``bool`` arrays of shape (H, W);
* relative depth is ``float32`` (H, W), **larger = closer** (inverse-depth
  like, arbitrary affine scale/shift), ``NaN`` where unknown.

Records hold file references, not pixels, so they are cheap and picklable
(they travel to worker processes).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Optional, Tuple

import numpy as np


@dataclass(frozen=True)
class DispFile:
    """A disparity map on disk and how to decode it.

    ``fmt`` is one of ``"pfm"``, ``"kitti"`` (uint16 PNG, value/256, 0 invalid),
    ``"png"`` (integer PNG/TIFF with explicit ``scale`` = value per pixel of
    disparity and ``invalid`` raw value), ``"npy"`` / ``"npz"`` (float maps) or
    ``"auto"`` (decided from the suffix; PNG means KITTI). ``negate`` flips the
    sign (RAFT-style negative disparities). After decoding, values ``<= 0``
    and non-finite values become NaN unless ``keep_nonpositive``.
    """

    path: Path
    fmt: str = "auto"
    scale: float = 1.0
    invalid: Optional[float] = None
    negate: bool = False

    def load(self) -> np.ndarray:
        from .io.disparity import read_disparity

        return read_disparity(self.path, fmt=self.fmt, scale=self.scale,
                              invalid=self.invalid, negate=self.negate)


@dataclass(frozen=True)
class MaskFile:
    """A mask on disk: the pixels whose raw value is in ``true_values`` are True.

    ``fmt`` is ``"png"`` (8-bit) or ``"npy"``. MiddEval3 ``mask0nocc.png``
    uses 255 = non-occluded, 128 = occluded, 0 = unknown, so its "noc" mask
    is ``true_values=(255,)``.
    """

    path: Path
    true_values: Tuple[int, ...] = (255,)
    fmt: str = "png"

    def load(self) -> np.ndarray:
        from .io.masks import read_mask

        return read_mask(self.path, true_values=self.true_values, fmt=self.fmt)


@dataclass(frozen=True)
class Frame:
    """Everything known about one stereo frame of a dataset.

    ``frame_id`` is stable and unique within the dataset (KITTI ``000046_10``,
    Middlebury scene name, ...). ``masks`` maps a mask name (``"noc"``, ...)
    to a file; the ``"all"`` mask is implicit: every pixel with valid GT.
    ``ndisp`` is the dataset's disparity search range when known (MiddEval3
    calib.txt, Middlebury v2 info.txt); ``max_disp`` an upper bound on valid
    GT if the dataset defines one.
    """

    dataset: str
    frame_id: str
    left_path: Optional[Path]
    right_path: Optional[Path]
    gt: Optional[DispFile] = None
    gt_right: Optional[DispFile] = None
    masks: Dict[str, MaskFile] = field(default_factory=dict)
    ndisp: Optional[int] = None
    meta: Dict[str, object] = field(default_factory=dict)

    def load_left(self) -> np.ndarray:
        from .io.images import read_image

        if self.left_path is None:
            from .errors import DatasetError
            raise DatasetError(f"{self.dataset}/{self.frame_id} has no left image")
        return read_image(self.left_path)

    def load_right(self) -> np.ndarray:
        from .io.images import read_image

        if self.right_path is None:
            from .errors import DatasetError
            raise DatasetError(f"{self.dataset}/{self.frame_id} has no right image")
        return read_image(self.right_path)

    def load_gt(self) -> np.ndarray:
        if self.gt is None:
            from .errors import DatasetError
            raise DatasetError(f"{self.dataset}/{self.frame_id}: no ground truth")
        return self.gt.load()

    def load_masks(self, gt: Optional[np.ndarray] = None) -> Dict[str, np.ndarray]:
        """All masks as bool arrays; ``"all"`` = finite GT > 0 (always present)."""
        if gt is None:
            gt = self.load_gt()
        out = {"all": np.isfinite(gt) & (gt > 0)}
        for name, mf in sorted(self.masks.items()):
            m = mf.load()
            if m.shape != gt.shape:
                from .errors import FormatError
                raise FormatError(mf.path, f"mask shape {m.shape} differs from GT shape {gt.shape}")
            out[name] = m & out["all"]
        return out


@dataclass
class Inputs:
    """What a confidence method may ask for on one (frame, input network).

    Every map is (H, W) at the frame's resolution; see the module docstring
    for units and orientation. Unavailable inputs are ``None``; the runner
    checks a method's ``needs`` against what is present before calling it.

    ``stack`` is the multi-scale disparity stack of shape (4, H, W): full,
    1/2, 1/4 and 1/8 resolution predictions, each upsampled and rescaled to
    full-resolution pixels (SEDNet's uncertainty head reads these).

    ``cost_volume`` is the input network's matching cost volume, float32 of shape
    (D, H, W): ``cost_volume[d, y, x]`` is the cost of matching left pixel (y, x) with
    right pixel (y, x - d) for integer disparity d = 0 .. D-1, **lower = better match**;
    +inf where x - d < 0 or the cost is undefined. ``right_cost_volume`` is the same
    for the right view: ``[d, y, x]`` matches right (y, x) with left (y, x + d).

    ``aux`` holds named auxiliary (H, W) float32 maps an input network provides
    beside its disparity (e.g. PSMNet's softmax peak probability); a method asks
    for one by listing ``"aux:<name>"`` in its needs.
    """

    disparity: np.ndarray
    right_disparity: Optional[np.ndarray] = None
    stack: Optional[np.ndarray] = None
    reldepth: Optional[np.ndarray] = None
    left_image: Optional[np.ndarray] = None
    right_image: Optional[np.ndarray] = None
    frame_id: str = ""
    dataset: str = ""
    input_name: str = ""
    ndisp: Optional[int] = None
    frame: Optional[Frame] = None
    cost_volume: Optional[np.ndarray] = None
    right_cost_volume: Optional[np.ndarray] = None
    aux: Dict[str, np.ndarray] = field(default_factory=dict)
    extra: Dict[str, object] = field(default_factory=dict)

    #: names a method can list in its ``needs`` (besides ``"aux:<name>"``)
    KNOWN_NEEDS = ("disparity", "right_disparity", "stack", "reldepth", "left_image", "right_image",
                   "cost_volume", "right_cost_volume")
    AUX_PREFIX = "aux:"

    @classmethod
    def is_known_need(cls, need: str) -> bool:
        return need in cls.KNOWN_NEEDS or (need.startswith(cls.AUX_PREFIX) and len(need) > len(cls.AUX_PREFIX))

    def available(self) -> set:
        have = {n for n in self.KNOWN_NEEDS if getattr(self, n) is not None}
        return have | {self.AUX_PREFIX + k for k, v in self.aux.items() if v is not None}

    @property
    def shape(self) -> Tuple[int, int]:
        return tuple(self.disparity.shape)

    def as_frame(self) -> Frame:
        """The :class:`Frame` these inputs belong to (a file-less record with the ids when the
        inputs were built by hand), for methods that find per-frame files with a FileLayout."""
        if self.frame is not None:
            return self.frame
        return Frame(dataset=self.dataset, frame_id=self.frame_id, left_path=None, right_path=None,
                     meta=dict(self.extra.get("frame_meta", {}) or {}))
