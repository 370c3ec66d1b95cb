"""Colour-mapped priors decoded exactly: OpenCV's colour maps are 256-entry lookup tables.

Monocular-depth scripts often save their output as a colour image, e.g. the Depth Anything V2
``run.py`` of the Un-ViTAStereo repository: min-max to uint8, then
``cv2.applyColorMap(u8, cv2.COLORMAP_PLASMA)``. Each colour of such an image is one entry of the
map's table, so the uint8 value behind every pixel is recovered exactly by looking its colour up
(:func:`decode`); nothing is guessed. A colour that is not in the table (a resized, blended or
JPEG-compressed image) is refused with the number of such pixels.

A few OpenCV maps give the same colour to two neighbouring values (cividis, pink,
twilight_shifted, viridis: 1-2 colours each); such a colour decodes to the mean of its values (an
error of at most 0.5 on the 0-255 scale) and :func:`ambiguity` says which, so a description of
the prior can state it. The cyclic maps (hsv, twilight) draw 0 and 255 alike: a pixel of that
colour cannot be decoded and is refused.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Dict, List, Tuple

import cv2
import numpy as np

from ..errors import ConfigError, FormatError

#: the colour maps of OpenCV by lower-case name (``plasma`` -> ``cv2.COLORMAP_PLASMA``)
COLORMAPS: Dict[str, int] = {n[len("COLORMAP_"):].lower(): getattr(cv2, n) for n in dir(cv2)
                             if n.startswith("COLORMAP_")}


def colormap_code(name: str) -> int:
    """OpenCV's code of colour map ``name`` (case-insensitive); ConfigError listing the known ones."""
    key = str(name).strip().lower()
    if key not in COLORMAPS:
        raise ConfigError(f"unknown colour map '{name}'; OpenCV's maps are {', '.join(sorted(COLORMAPS))}")
    return COLORMAPS[key]


def _pack(bgr: np.ndarray) -> np.ndarray:
    b = bgr.astype(np.uint32)
    return (b[..., 0] << 16) | (b[..., 1] << 8) | b[..., 2]


@lru_cache(maxsize=None)
def _table(name: str) -> Tuple[np.ndarray, np.ndarray, Tuple[Tuple[int, ...], ...]]:
    """(sorted packed colours, the value each decodes to, the value groups sharing a colour)."""
    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8).reshape(256, 1), colormap_code(name)).reshape(256, 3)
    packed = _pack(lut)
    colours, inverse = np.unique(packed, return_inverse=True)
    sums = np.bincount(inverse, weights=np.arange(256), minlength=colours.size)
    counts = np.bincount(inverse, minlength=colours.size)
    groups = tuple(tuple(int(v) for v in np.flatnonzero(inverse == i)) for i in np.flatnonzero(counts > 1))
    return colours, (sums / counts).astype(np.float32), groups


def ambiguity(name: str) -> List[Tuple[int, ...]]:
    """The groups of values that colour map ``name`` draws in one colour (empty for most maps)."""
    return list(_table(name)[2])


def decode(bgr: np.ndarray, name: str, path="image") -> np.ndarray:
    """The 0-255 values (float32 (H, W)) behind a colour-mapped uint8 BGR image (as cv2.imread
    gives it). Every pixel's colour must be an entry of the map's table, else FormatError."""
    img = np.asarray(bgr)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise FormatError(path, f"a colour-mapped prior must be an 8-bit 3-channel image, got shape {img.shape} "
                                f"dtype {img.dtype}")
    colours, values, _ = _table(name)
    packed = _pack(img)
    idx = np.clip(np.searchsorted(colours, packed), 0, colours.size - 1)
    hit = colours[idx] == packed
    cyclic = [g for g in _table(name)[2] if g[-1] - g[0] > 1]
    if cyclic and hit.any():
        lut_idx = np.searchsorted(colours, _pack(cv2.applyColorMap(np.array([[g[0]] for g in cyclic], np.uint8),
                                                                   colormap_code(name))).ravel())
        n_cyc = int(np.isin(idx[hit], lut_idx).sum())
        if n_cyc:
            raise FormatError(path, f"{n_cyc} pixels have the colour OpenCV's cyclic '{name}' map gives to both "
                                    f"{' and '.join(str(v) for v in cyclic[0])}: their values cannot be recovered; "
                                    f"save the prior's raw values (.npy, 16-bit PNG) or use a non-cyclic map")
    if not hit.all():
        bad = int((~hit).sum())
        raise FormatError(path, f"{bad} of {hit.size} pixels have colours that are not in OpenCV's "
                                f"'{name}' map (another map, or a resized / lossy image?); save the prior's raw "
                                f"values (.npy, 16-bit PNG) or give the right colormap=")
    return values[idx]
