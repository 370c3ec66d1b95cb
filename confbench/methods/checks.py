"""Parameter and input checks shared by the measure modules (hand-crafted, cost-volume), and the
frame context their errors carry."""
from __future__ import annotations

import math
from typing import Optional, Sequence

import cv2
import numpy as np

from ..errors import ConfigError, InputError


def nonneg(value, what: str) -> float:
    """``value`` as a finite float >= 0, else ConfigError naming ``what``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{what} must be a number >= 0, got {value!r}") from None
    if not (v >= 0 and math.isfinite(v)):
        raise ConfigError(f"{what} must be a finite number >= 0, got {value!r}")
    return v


def positive(value, what: str) -> float:
    """``value`` as a float > 0 (inf allowed where a measure accepts it), else ConfigError."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{what} must be a number > 0, got {value!r}") from None
    if not v > 0:
        raise ConfigError(f"{what} must be > 0, got {value!r}")
    return v


def grey_image(image, name: str = "left_image", shape: Optional[Sequence[int]] = None) -> np.ndarray:
    """uint8 (H, W) grey of a uint8 RGB (H, W, 3) or grey (H, W) image (OpenCV's RGB2GRAY);
    ``shape``: the size it must have (the disparity's)."""
    im = np.asarray(image)
    if im.dtype != np.uint8:
        raise InputError(f"{name}: expected a uint8 image (RGB (H, W, 3) or grey (H, W)), got dtype {im.dtype}")
    if im.ndim == 3 and im.shape[2] == 3:
        g = cv2.cvtColor(np.ascontiguousarray(im), cv2.COLOR_RGB2GRAY)
    elif im.ndim == 2:
        g = np.ascontiguousarray(im)
    else:
        raise InputError(f"{name}: expected shape (H, W, 3) RGB or (H, W) grey, got {im.shape}")
    if shape is not None and g.shape != tuple(shape):
        raise InputError(f"{name}: image size {g.shape} differs from the disparity size {tuple(shape)}")
    return g


def frame_context(inputs) -> str:
    """"dataset/frame (input 'name')" of a method's inputs, for error messages."""
    where = "/".join(s for s in (inputs.dataset, inputs.frame_id) if s) or "frame"
    return where + (f" (input '{inputs.input_name}')" if inputs.input_name else "")


def call_in_context(inputs, fn, *args, **kw):
    """``fn(*args, **kw)``; an InputError gains the frame context."""
    try:
        return fn(*args, **kw)
    except InputError as exc:
        raise InputError(f"{frame_context(inputs)}: {exc}") from exc
