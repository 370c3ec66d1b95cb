"""Evaluation masks -> bool (H, W).

Formats (``MaskFile.fmt``):

* ``"png"``: 8/16-bit image (one channel, or three identical channels); True
  where the raw value is in ``true_values``. MiddEval3/ETH3D ``mask0nocc.png``:
  255 = non-occluded, 128 = occluded, 0 = unknown -> noc = ``(255,)``.
  SceneFlow ``occlusion/left`` PNGs: 255 = occluded -> noc = ``(0,)``.
* ``"kitti-valid"``: a KITTI uint16 disparity PNG; True where it has a
  disparity (raw != 0); used for KITTI ``disp_noc`` folders.
* ``"npy"``: a .npy array; bool arrays are used as they are, numeric arrays
  are compared against ``true_values``.
"""
from __future__ import annotations

import numpy as np

from ..errors import ConfigError

MASK_FORMATS = ("png", "kitti-valid", "npy")


def read_mask(path, true_values=(255,), fmt: str = "png") -> np.ndarray:
    """Read a mask file as a bool (H, W) array (see the module docstring for ``fmt``)."""
    if fmt == "png":
        from .png import imdecode_unchanged, single_channel

        raw = single_channel(path, imdecode_unchanged(path), what="mask")
        return np.isin(raw, np.asarray(tuple(true_values)))
    if fmt == "kitti-valid":
        from .png import read_kitti_png

        return np.isfinite(read_kitti_png(path))
    if fmt == "npy":
        from .arrays import as_2d, read_npy

        raw = as_2d(path, read_npy(path))
        if raw.dtype == np.bool_:
            return np.ascontiguousarray(raw)
        return np.isin(raw, np.asarray(tuple(true_values)))
    raise ConfigError(f"unknown mask format '{fmt}' for {path}; known: {', '.join(MASK_FORMATS)}")
