"""Integer disparity images: KITTI uint16 PNGs and generic scaled PNG/TIFF.

* KITTI: uint16, disparity = value / 256, 0 = no disparity.
* scaled: 8- or 16-bit single-channel PNG/TIFF, disparity = value / ``scale``;
  raw 0 and raw == ``invalid`` are invalid.

3/4-channel 8-bit PNGs are refused: they are colour-mapped visualisations, not
raw values. The one exception is an image whose three colour channels are
identical (grayscale saved as RGB, as the Middlebury 2001 Tsukuba ground
truth is); it is read as its single channel.
"""
from __future__ import annotations


import cv2
import numpy as np

from .files import positive_scale
from ..errors import FormatError
from .files import atomic_write_bytes, read_bytes

COLOURMAP_MSG = "looks like a colour-mapped visualisation ({c}-channel {b}-bit), not raw disparity"


def imdecode_unchanged(path) -> np.ndarray:
    """Decode an image file with ``cv2.IMREAD_UNCHANGED``; any failure -> FormatError."""
    buf = read_bytes(path)
    if not buf:
        raise FormatError(path, "file is empty")
    try:
        img = cv2.imdecode(np.frombuffer(buf, np.uint8), cv2.IMREAD_UNCHANGED)
    except Exception as exc:  # cv2.error and friends on corrupt data
        raise FormatError(path, f"cannot decode image ({type(exc).__name__}: {str(exc).strip()[:200]})") from None
    if img is None or not isinstance(img, np.ndarray) or img.size == 0 or img.ndim not in (2, 3):
        raise FormatError(path, "cannot decode image (not a readable PNG/TIFF/JPEG or corrupt data)")
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    return img


def single_channel(path, img: np.ndarray, what: str = "disparity") -> np.ndarray:
    """Reduce a decoded image to (H, W): accept 1 channel or 3 identical channels, refuse colour."""
    if img.ndim == 2:
        return img
    c = img.shape[2]
    if c == 3 and (img[..., 1] == img[..., 0]).all() and (img[..., 2] == img[..., 0]).all():
        return np.ascontiguousarray(img[..., 0])
    bits = img.dtype.itemsize * 8
    if c in (3, 4) and img.dtype == np.uint8:
        msg = COLOURMAP_MSG.format(c=c, b=bits).replace("raw disparity", f"raw {what}")
        if what == "relative depth":
            msg += ("; if it is an OpenCV colour map of the prior (e.g. Depth Anything V2's PLASMA PNGs), name the "
                    "map to decode it exactly: --reldepth files:DIR:colormap=plasma (config colormap = \"plasma\")")
        raise FormatError(path, msg)
    raise FormatError(path, f"has {c} channels ({img.dtype}), expected a single-channel {what} image")


def read_kitti_png(path) -> np.ndarray:
    """KITTI disparity PNG -> float32 (H, W) pixels: uint16 value / 256, 0 -> NaN."""
    img = imdecode_unchanged(path)
    if img.ndim == 3 and img.dtype == np.uint8 and img.shape[2] in (3, 4):
        raise FormatError(path, COLOURMAP_MSG.format(c=img.shape[2], b=8))
    img = single_channel(path, img)
    if img.dtype != np.uint16:
        raise FormatError(path, f"KITTI disparity PNGs are 16-bit (value/256), this one is {img.dtype}; "
                                f"for other encodings use fmt='png' with an explicit scale")
    d = img.astype(np.float32) / np.float32(256.0)
    d[img == 0] = np.nan
    return d


def encode_kitti(disp) -> np.ndarray:
    """The uint16 KITTI encoding: max(round(d*256), 1) for valid d (finite, > 0), 0 otherwise, clipped to 65535.

    ``round`` is numpy's round-half-to-even (``np.rint``).
    """
    d = np.asarray(disp, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    raw = np.zeros(d.shape, np.uint16)
    v = np.maximum(np.rint(d[valid] * 256.0), 1.0)
    raw[valid] = np.minimum(v, 65535.0).astype(np.uint16)
    return raw


def write_kitti_png(path, disp) -> None:
    """Write a disparity map (pixels, NaN/<=0 invalid) as a KITTI uint16 PNG, atomically."""
    d = np.asarray(disp)
    if d.ndim != 2 or d.size == 0:
        raise FormatError(path, f"cannot write an array of shape {d.shape} as a KITTI PNG: expected (H, W)")
    ok, enc = cv2.imencode(".png", encode_kitti(d))
    if not ok:
        raise FormatError(path, "PNG encoding failed")
    atomic_write_bytes(path, enc.tobytes())


def read_scaled_png(path, scale: float, invalid=None, zero_invalid: bool = True) -> np.ndarray:
    """Integer PNG/TIFF (8/16-bit, one channel) -> float32 value / ``scale``.

    ``scale`` = raw units per pixel of disparity (KITTI 256, CREStereo data 32,
    Middlebury v2 from info.txt). Raw ``invalid`` -> NaN; raw 0 -> NaN unless
    ``zero_invalid`` is False (e.g. confidence maps, where 0 is a value).
    """
    scale = positive_scale(scale)
    img = single_channel(path, imdecode_unchanged(path))
    if img.dtype not in (np.uint8, np.uint16):
        raise FormatError(path, f"is a {img.dtype} image, expected 8- or 16-bit integers "
                                f"(float TIFFs: use fmt='tiff')")
    d = img.astype(np.float32) / np.float32(scale)
    if zero_invalid:
        d[img == 0] = np.nan
    if invalid is not None:
        d[img == invalid] = np.nan
    return d
