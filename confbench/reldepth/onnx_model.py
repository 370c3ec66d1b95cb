"""Relative depth from an ONNX monocular network run by onnxruntime (Depth Anything V2 conventions).

Defaults follow Depth Anything V2 (see ``shared/docs/input-formats.md``):

* input: RGB / 255, ImageNet mean (0.485, 0.456, 0.406) and std
  (0.229, 0.224, 0.225), NCHW float32, resized **bicubically** (a registry
  entry's ``input.interpolation`` overrides: PyDNet++ is resized bilinearly);
* size: when the model's input has a fixed height and width (read from the
  session), exactly that; otherwise "lower bound, keep aspect": the image is
  scaled so that both sides are >= ``size`` (518), each side rounded to a
  multiple of ``multiple`` (14) and never below ``size``;
  ``keep_aspect=False`` uses ``size`` x ``size``; ``size=[H, W]`` forces a size;
* output: the first output, squeezed to (H, W), relative *inverse* depth
  (``orientation="closer"``); ``"farther"`` negates it; resized back to the
  image size **bilinearly**.

``normalize="unit"`` feeds RGB/255 without mean/std, ``"none"`` raw 0–255;
or pass ``mean``/``std``/``scale`` explicitly. A registry entry's ``input``
conventions are the defaults when ``model`` is a registry name.
onnxruntime options: ``threads`` (intra-op threads; default onnxruntime's),
``providers`` (default ``["CPUExecutionProvider"]``).
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from ..errors import ConfigError, InputError
from .base import RELDEPTH, ModelFileMixin, RelDepthProvider, resize_map, squeeze_map

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
NORMALIZATIONS = {"imagenet": (IMAGENET_MEAN, IMAGENET_STD), "unit": ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))}


def constrain_multiple(x: float, multiple: int, min_val: int = 0) -> int:
    """Round ``x`` to a multiple of ``multiple``; round up instead if that falls below ``min_val``."""
    y = int(round(x / multiple) * multiple)
    if y < min_val:
        y = int(math.ceil(x / multiple) * multiple)
    return max(y, multiple)


def network_size(h: int, w: int, size: int = 518, multiple: int = 14, keep_aspect: bool = True):
    """Depth Anything V2's input size for an (h, w) image: (H, W), both >= ``size``, multiples of ``multiple``."""
    if not keep_aspect:
        s = constrain_multiple(size, multiple, size)
        return s, s
    scale = max(size / h, size / w)
    return constrain_multiple(h * scale, multiple, size), constrain_multiple(w * scale, multiple, size)


def normalise_image(img: np.ndarray, scale: float, mean: Sequence[float], std: Sequence[float]) -> np.ndarray:
    """uint8/float RGB (H, W, 3) -> float32 ((x / scale) - mean) / std, channel-last."""
    x = np.asarray(img, dtype=np.float32) / np.float32(scale)
    return (x - np.asarray(mean, np.float32)) / np.asarray(std, np.float32)


@RELDEPTH.register("onnx", description="an ONNX monocular network (Depth Anything V2 conventions) via onnxruntime")
class OnnxRelDepth(ModelFileMixin, RelDepthProvider):
    kind = "onnx"
    _runtime_attrs = ("_session",)

    def __init__(self, model, size=None, keep_aspect: bool = True, multiple: int = 14,
                 normalize: Optional[str] = None, mean=None, std=None, scale: Optional[float] = None,
                 orientation: Optional[str] = None, output: int = 0, interpolation: Optional[str] = None,
                 threads: Optional[int] = None, providers=None, name: Optional[str] = None):
        self._resolve(model)
        conv = (self.entry or {}).get("input", {})
        out_conv = (self.entry or {}).get("output", {})
        if normalize is not None:
            if normalize == "none":
                m, s, sc = (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), 1.0
            elif normalize in NORMALIZATIONS:
                (m, s), sc = NORMALIZATIONS[normalize], 255.0
            else:
                raise ConfigError(f"onnx relative depth: normalize must be one of {sorted(NORMALIZATIONS) + ['none']}, got {normalize!r}")
        else:
            m, s, sc = conv.get("mean", IMAGENET_MEAN), conv.get("std", IMAGENET_STD), conv.get("scale", 255.0)
        self.mean = tuple(float(v) for v in (mean if mean is not None else m))
        self.std = tuple(float(v) for v in (std if std is not None else s))
        self.scale = float(scale if scale is not None else sc)
        self.orientation = orientation or out_conv.get("orientation", "closer")
        if self.orientation not in ("closer", "farther"):
            raise ConfigError(f"onnx relative depth: orientation must be 'closer' or 'farther', got {self.orientation!r}")
        if size is not None and not isinstance(size, int):
            size = [int(v) for v in size]
            if len(size) != 2:
                raise ConfigError(f"onnx relative depth: size must be an int (short side) or [H, W], got {size!r}")
        self.size, self.keep_aspect, self.multiple = size, bool(keep_aspect), int(multiple)
        self.output = int(output)
        self.interpolation = interpolation or conv.get("interpolation", "bicubic")
        self.threads = threads
        self.providers = list(providers) if providers else ["CPUExecutionProvider"]
        self.name = name or f"{self.registry_name or self.model_path.stem} (onnx)"
        self._session = None


    @property
    def session(self):
        if self._session is None:
            from ..models.sessions import get_session

            self._session = get_session(self.model_path, self.threads or 0, self.providers,
                                        what="ONNX relative-depth model")
            shape = self._session.get_inputs()[0].shape
            if len(shape) != 4:
                raise InputError(f"{self.model_path}: input has shape {shape}, expected 4 axes (1x3xHxW or 1xHxWx3)")
        return self._session

    def params(self) -> dict:
        return {"model_sha256": self.model_sha256, "size": self.size, "keep_aspect": self.keep_aspect,
                "multiple": self.multiple, "mean": self.mean, "std": self.std, "scale": self.scale,
                "orientation": self.orientation, "output": self.output, "interpolation": self.interpolation}

    def input_layout(self):
        """("NCHW" | "NHWC", fixed (H, W) or None) read from the session's first input."""
        shape = self.session.get_inputs()[0].shape
        nhwc = shape[3] == 3 and shape[1] != 3
        hw = (shape[1], shape[2]) if nhwc else (shape[2], shape[3])
        fixed = tuple(hw) if all(isinstance(v, int) and v > 0 for v in hw) else None
        return ("NHWC" if nhwc else "NCHW"), fixed

    def target_size(self, h: int, w: int):
        """The (H, W) fed to the network for an h x w image."""
        layout, fixed = self.input_layout()
        if fixed is not None:
            if isinstance(self.size, list) and tuple(self.size) != fixed:
                raise ConfigError(f"{self.model_path}: the model's input is fixed at {fixed[0]}x{fixed[1]}, "
                                  f"size={self.size} cannot be used")
            return fixed
        if isinstance(self.size, list):
            return tuple(self.size)
        return network_size(h, w, self.size or 518, self.multiple, self.keep_aspect)

    def run_network(self, left_image: np.ndarray) -> np.ndarray:
        """The raw first-output map at network resolution (no orientation change, no resize back)."""
        if left_image is None:
            raise InputError(f"{self.name}: needs the left image")
        h, w = left_image.shape[:2]
        th, tw = self.target_size(h, w)
        layout, _ = self.input_layout()
        img = resize_map(np.asarray(left_image, np.float32), (th, tw), self.interpolation)
        x = normalise_image(img, self.scale, self.mean, self.std)
        x = x[None] if layout == "NHWC" else x.transpose(2, 0, 1)[None]
        sess = self.session
        outs = sess.run(None, {sess.get_inputs()[0].name: np.ascontiguousarray(x, np.float32)})
        if self.output >= len(outs):
            raise ConfigError(f"{self.model_path}: output index {self.output} requested, the model has {len(outs)}")
        return squeeze_map(outs[self.output], str(self.model_path)).astype(np.float32)
