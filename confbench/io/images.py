"""Stereo images: any readable image -> uint8 (H, W, 3) RGB.

Grayscale is replicated to three channels, alpha is dropped, 16-bit images
are scaled to 8 bits (value / 257, rounded).
"""
from __future__ import annotations

import struct
from pathlib import Path
from typing import Tuple

import numpy as np

from ..errors import FormatError


def read_image(path) -> np.ndarray:
    """Read an image as uint8 (H, W, 3) RGB; unreadable / unsupported -> FormatError."""
    from .png import imdecode_unchanged

    img = imdecode_unchanged(path)
    if img.dtype == np.uint16:
        img = np.rint(img.astype(np.float32) / np.float32(257.0)).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise FormatError(path, f"image sample type {img.dtype} is not supported, expected 8- or 16-bit")
    if img.ndim == 2:
        return np.repeat(img[:, :, None], 3, axis=2)
    c = img.shape[2]
    if c == 3:
        return np.ascontiguousarray(img[:, :, ::-1])
    if c == 4:
        return np.ascontiguousarray(img[:, :, 2::-1])
    raise FormatError(path, f"image has {c} channels, expected 1, 3 or 4")


def _png_size(path: Path):
    try:
        with open(path, "rb") as fh:
            head = fh.read(24)
    except OSError:
        return None
    if len(head) == 24 and head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
        w, h = struct.unpack(">II", head[16:24])
        if w > 0 and h > 0:
            return int(h), int(w)
    return None


def image_size(path) -> Tuple[int, int]:
    """(H, W) of an image, from the PNG header when possible, else by decoding; FormatError if unreadable."""
    p = Path(path)
    if not p.is_file():
        raise FormatError(p, "file not found")
    hw = _png_size(p)
    if hw is not None:
        return hw
    from .png import imdecode_unchanged

    img = imdecode_unchanged(p)
    return tuple(img.shape[:2])
