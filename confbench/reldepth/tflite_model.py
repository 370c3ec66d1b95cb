"""Relative depth from a TFLite monocular network (PyDNet++ by default) via ``ai_edge_litert``.

Needs the optional extra: ``pip install confbench[tflite]`` (the
``ai-edge-litert`` package). Conventions, defaulting to the registry entry
when ``model`` is a registry name (PyDNet++: input 1x448x640x3 RGB float in
[0, 1]; first output larger = farther):

* the image is resized (``interpolation``, bilinear by default) to the
  model's fixed input size read from the interpreter, scaled by 1/``scale``
  (255) after subtracting nothing (``mean``/``std`` optional), NHWC float32;
* output ``output`` (0) is squeezed to (H, W), resized back bilinearly and,
  for ``orientation="farther"`` (PyDNet++), negated so that larger = closer;
* kernels: TFLite's built-in kernels by default (``xnnpack=False``); the
  XNNPACK delegate (``xnnpack=True``, ~3x faster) computes PyDNet++'s
  dynamic-range-quantised convolutions differently: its output differs from
  the built-in (= reference) kernels by up to 40 (of ~330) on KITTI 2015
  000046 (measured; see :mod:`confbench.reldepth.pydnet_convert`).
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from ..errors import ConfigError, InputError
from .base import RELDEPTH, ModelFileMixin, RelDepthProvider, resize_map, squeeze_map
from .onnx_model import normalise_image

EXTRA_MSG = ("the TFLite relative-depth provider needs the 'ai-edge-litert' package: "
             "pip install confbench[tflite]  (or: pip install ai-edge-litert)")


def _interpreter_class():
    try:
        from ai_edge_litert.interpreter import Interpreter
    except ImportError:
        raise ConfigError(EXTRA_MSG) from None
    return Interpreter


@RELDEPTH.register("tflite", description="a TFLite monocular network (PyDNet++) via ai_edge_litert")
class TfliteRelDepth(ModelFileMixin, RelDepthProvider):
    kind = "tflite"
    _runtime_attrs = ("_interp",)

    def __init__(self, model="pydnet++", orientation: Optional[str] = None, output: Optional[int] = None,
                 mean=None, std=None, scale: Optional[float] = None, interpolation: Optional[str] = None,
                 threads: Optional[int] = None, name: Optional[str] = None, xnnpack: bool = False):
        _interpreter_class()  # fail early with the install hint
        self.xnnpack = bool(xnnpack)
        self._resolve(model)
        conv = (self.entry or {}).get("input", {})
        out_conv = (self.entry or {}).get("output", {})
        self.mean = tuple(float(v) for v in (mean if mean is not None else conv.get("mean", (0.0, 0.0, 0.0))))
        self.std = tuple(float(v) for v in (std if std is not None else conv.get("std", (1.0, 1.0, 1.0))))
        self.scale = float(scale if scale is not None else conv.get("scale", 255.0))
        self.interpolation = interpolation or conv.get("interpolation", "bilinear")
        self.orientation = orientation or out_conv.get("orientation", "farther")
        if self.orientation not in ("closer", "farther"):
            raise ConfigError(f"tflite relative depth: orientation must be 'closer' or 'farther', got {self.orientation!r}")
        self.output = int(output if output is not None else out_conv.get("index", 0))
        self.threads = threads
        self.name = name or f"{self.registry_name or self.model_path.stem} (tflite)"
        self._interp = None


    @property
    def interpreter(self):
        if self._interp is None:
            Interpreter = _interpreter_class()
            try:
                from ai_edge_litert.interpreter import OpResolverType

                rt = OpResolverType.AUTO if self.xnnpack else OpResolverType.BUILTIN_WITHOUT_DEFAULT_DELEGATES
                it = Interpreter(model_path=str(self.model_path), num_threads=self.threads,
                                 experimental_op_resolver_type=rt)
                it.allocate_tensors()
            except Exception as exc:
                raise InputError(f"{self.model_path}: the TFLite interpreter cannot load the model "
                                 f"({type(exc).__name__}: {str(exc)[:300]})") from None
            shape = it.get_input_details()[0]["shape"]
            if len(shape) != 4 or shape[3] != 3:
                raise InputError(f"{self.model_path}: input has shape {list(shape)}, expected 1xHxWx3 (NHWC RGB)")
            dtype = it.get_input_details()[0]["dtype"]
            if np.dtype(dtype) != np.float32:
                raise InputError(f"{self.model_path}: input type is {np.dtype(dtype)}, expected float32 "
                                 f"(quantised-input models are not supported)")
            self._interp = it
        return self._interp

    def input_size(self):
        shape = self.interpreter.get_input_details()[0]["shape"]
        return int(shape[1]), int(shape[2])

    def params(self) -> dict:
        return {"model_sha256": self.model_sha256, "mean": self.mean, "std": self.std, "scale": self.scale,
                "interpolation": self.interpolation, "orientation": self.orientation, "output": self.output,
                "kernels": "XNNPACK delegate" if self.xnnpack else "TFLite built-in kernels"}

    def run_network(self, left_image: np.ndarray) -> np.ndarray:
        """The raw output map at network resolution (no orientation change, no resize back)."""
        if left_image is None:
            raise InputError(f"{self.name}: needs the left image")
        it = self.interpreter
        inp = it.get_input_details()[0]
        img = resize_map(np.asarray(left_image, np.float32), self.input_size(), self.interpolation)
        x = normalise_image(img, self.scale, self.mean, self.std)[None]
        it.set_tensor(inp["index"], np.ascontiguousarray(x, np.float32))
        it.invoke()
        outs = it.get_output_details()
        if self.output >= len(outs):
            raise ConfigError(f"{self.model_path}: output index {self.output} requested, the model has {len(outs)}")
        return squeeze_map(it.get_tensor(outs[self.output]["index"]), str(self.model_path)).astype(np.float32)
