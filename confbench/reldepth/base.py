"""Relative-depth providers: the base class, the registry, the on-disk cache and ``make_reldepth``.

DDCV (and any other method that declares ``needs = {"reldepth"}``) compares
the disparity with a *relative depth* map R of the same frame. Convention
(see :mod:`confbench.frame`): R is ``float32`` (H, W) at the frame's
resolution, **larger = closer** (inverse-depth like), with an unknown
positive affine scale and shift; ``NaN`` only where the provider truly has
no value.

A provider is built from a spec by :func:`make_reldepth`::

    make_reldepth("simulated")                                  # GT-derived, strength 0.5
    make_reldepth({"type": "simulated", "strength": 0.2, "seed": 3})
    make_reldepth({"type": "files", "root": "priors/", "orientation": "farther"})
    make_reldepth({"type": "onnx", "model": "depth-anything-v2-small"})
    make_reldepth({"type": "tflite", "model": "pydnet++"})
    make_reldepth("none")                                       # -> None: no prior

Computed priors are cached when ``provide`` is given a ``cache_dir``:
``<cache_dir>/<label-slug>-<params-hash>/<dataset>/<frame_id>.npy``, written
atomically, so two providers with different parameters never share a file.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Optional

import numpy as np

from ..errors import ConfigError, InputError
from ..frame import Frame
from ..registry import Registry

#: provider factories: ``RELDEPTH.get(type)(**params) -> RelDepthProvider``
RELDEPTH = Registry("relative depth provider", entry_point_group="confbench.reldepth",
                    builtin_modules=[f"confbench.reldepth.{m}" for m in ("files", "onnx_model", "simulated", "tflite_model")])


from ..naming import slug as slugify  # noqa: E402  (the one slug function)


def _safe_relpath(part: str) -> str:
    """A frame id / dataset name turned into a relative path that cannot escape its folder."""
    pieces = [slugify(p) for p in str(part).replace("\\", "/").split("/") if p not in ("", ".", "..")]
    return "/".join(pieces) or "x"


def atomic_save_npy(path: Path, arr: np.ndarray) -> None:
    """Write ``arr`` to ``path`` (.npy) atomically (see :mod:`confbench.atomic`)."""
    from ..atomic import atomic_write_with

    atomic_write_with(path, lambda fh: np.save(fh, arr, allow_pickle=False))


from ..checksum import sha256_file  # noqa: E402,F401  (re-exported: providers record model checksums)


class RelDepthProvider:
    """Base class: subclasses implement :meth:`compute` (and usually :meth:`params`).

    ``provide(frame, left_image, gt, cache_dir)`` returns the frame's relative
    depth, float32 (H, W) at the size of ``left_image`` (uint8 (H, W, 3) RGB),
    larger = closer. ``gt`` (float32 disparity, NaN invalid) is only used by
    simulated providers; real providers ignore it. With ``cache_dir`` the
    result is read from / written to the cache described in the module
    docstring.
    """

    #: registry type name ("files", "onnx", "tflite", "simulated")
    kind: str = ""
    #: label for tables and plots, e.g. "pydnet++ (tflite)", "simulated(strength=0.5)"
    name: str = ""
    #: True when the prior is derived from ground truth (not a real monocular network)
    simulated: bool = False
    #: whether results are worth caching (reading files is not)
    cacheable: bool = True

    # -- subclass API -------------------------------------------------------
    def compute(self, frame: Frame, left_image: Optional[np.ndarray], gt: Optional[np.ndarray]) -> np.ndarray:
        raise NotImplementedError

    def params(self) -> dict:
        """JSON-serialisable parameters that determine the output (they key the cache)."""
        return {}

    def describe(self) -> dict:
        """Provenance for run.json: type, label, params, model path/sha256 (if any), simulated flag."""
        d = {"type": self.kind, "label": self.name, "params": self.params(), "simulated": bool(self.simulated)}
        if self.simulated:
            d["note"] = "relative depth simulated from ground truth"
        return d

    # -- shared machinery ---------------------------------------------------
    def cache_key(self) -> str:
        """``<label-slug>-<8 hex of the params hash>``: the cache folder of this provider."""
        blob = json.dumps({"type": self.kind, "params": self.params()}, sort_keys=True, default=str)
        return f"{slugify(self.name)}-{hashlib.sha256(blob.encode()).hexdigest()[:8]}"

    def cache_path(self, cache_dir: Path, frame: Frame) -> Path:
        return (Path(cache_dir) / self.cache_key() / _safe_relpath(frame.dataset or "dataset")
                / (_safe_relpath(frame.frame_id) + ".npy"))

    def provide(self, frame: Frame, left_image: Optional[np.ndarray] = None, gt: Optional[np.ndarray] = None,
                cache_dir: Optional[Path] = None) -> np.ndarray:
        shape = _expected_shape(left_image, gt)
        path = self.cache_path(cache_dir, frame) if (cache_dir is not None and self.cacheable) else None
        if path is not None and path.is_file():
            try:
                cached = np.load(path, allow_pickle=False)
            except (OSError, ValueError):
                cached = None  # a damaged cache file is recomputed
            if cached is not None and cached.ndim == 2 and (shape is None or cached.shape == shape):
                return cached.astype(np.float32, copy=False)
        out = np.asarray(self.compute(frame, left_image, gt), dtype=np.float32)
        if out.ndim != 2 or (shape is not None and out.shape != shape):
            raise InputError(f"{self.name}: relative depth for {frame.dataset}/{frame.frame_id} has shape "
                             f"{out.shape}, expected {shape} (the frame's size)")
        if path is not None:
            atomic_save_npy(path, out)
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"


def resize_map(arr: np.ndarray, shape, interpolation: str = "bilinear") -> np.ndarray:
    """Resize a float (H, W) or (H, W, C) array to ``shape`` = (H, W) with OpenCV (pixel-centre aligned)."""
    import cv2

    flags = {"bilinear": cv2.INTER_LINEAR, "bicubic": cv2.INTER_CUBIC, "area": cv2.INTER_AREA,
             "nearest": cv2.INTER_NEAREST}
    if interpolation not in flags:
        raise ConfigError(f"unknown interpolation {interpolation!r}, expected one of {sorted(flags)}")
    h, w = int(shape[0]), int(shape[1])
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    if arr.shape[:2] == (h, w):
        return arr
    return cv2.resize(arr, (w, h), interpolation=flags[interpolation])


def squeeze_map(a: np.ndarray, what: str) -> np.ndarray:
    """Squeeze a network output such as (1, H, W), (1, 1, H, W) or (1, H, W, 1) to (H, W)."""
    a = np.asarray(a)
    while a.ndim > 2 and (a.shape[0] == 1 or a.shape[-1] == 1):
        a = a[0] if a.shape[0] == 1 else a[..., 0]
    if a.ndim != 2:
        raise InputError(f"{what}: output has shape {a.shape}, expected one (H, W) map")
    return a


class ModelFileMixin:
    """Shared bits of the network providers: model resolution, checksum, provenance."""

    model_ref: str = ""
    model_path: Path
    registry_name: Optional[str] = None
    _sha: Optional[str] = None
    #: attributes holding a runtime (a session, an interpreter): not pickled, rebuilt lazily in a worker
    _runtime_attrs: tuple = ()

    def __getstate__(self):
        return {k: (None if k in self._runtime_attrs else v) for k, v in self.__dict__.items()}

    def _resolve(self, model) -> None:
        from ..models.registry import get_entry, registry_names, resolve_model

        self.model_ref = str(model)
        self.model_path = resolve_model(model)
        self.registry_name = self.model_ref if self.model_ref in registry_names() else None
        if self.registry_name is None:  # a path to a known model file: adopt its entry's conventions
            for n in registry_names():
                if get_entry(n)["filename"] == self.model_path.name and get_entry(n)["type"] == self.kind:
                    self.registry_name = n
                    break
        self.entry = get_entry(self.registry_name) if self.registry_name else None

    @property
    def model_sha256(self) -> str:
        if self._sha is None:
            self._sha = sha256_file(self.model_path)
        return self._sha

    def model_info(self) -> dict:
        from ..models.registry import where_found

        model = str(self.model_path) if self.registry_name is None or self.model_ref != self.registry_name \
            else f"{self.registry_name}: {self.model_path.name} {where_found(self.model_path)}"
        info = {"model": model, "model_sha256": self.model_sha256}
        if self.entry is not None:
            info["registry_name"] = self.registry_name
            info["licence"] = self.entry.get("licence")
            if self.entry.get("sha256"):
                info["sha256_matches_registry"] = self.entry["sha256"].lower() == self.model_sha256
        return info

    def compute(self, frame, left_image, gt):
        """The network's output (``run_network``) resized back to the image, made larger = closer."""
        raw = self.run_network(left_image)
        r = resize_map(raw, left_image.shape[:2], "bilinear")
        return -r if self.orientation == "farther" else r

    def describe(self) -> dict:
        d = super().describe()
        d.update(self.model_info())
        return d


def _expected_shape(left_image, gt):
    if left_image is not None:
        return tuple(np.shape(left_image)[:2])
    if gt is not None:
        return tuple(np.shape(gt)[:2])
    return None





def provider_types() -> list:
    """Names of the registered provider types."""
    return RELDEPTH.names()


def make_reldepth(spec: Any) -> Optional[RelDepthProvider]:
    """Build a relative-depth provider from a spec; ``"none"`` / ``None`` gives ``None`` (no prior).

    ``spec`` is one of:

    * an existing :class:`RelDepthProvider` (returned as is);
    * ``"simulated"`` (strength 0.5, seed 0), ``"none"``, or ``"auto"``
      (:func:`confbench.reldepth.auto.best_offline_provider`: a real model
      if one is available offline, else simulated — the caller should print
      which one it got, ``provider.describe()`` says);
    * a models-registry name (``"depth-anything-v2-small"``, ``"pydnet++"``)
      or a path to a ``.onnx`` / ``.tflite`` file, or a folder of prior files;
    * a dict with ``type`` in ``files | onnx | tflite | simulated`` and the
      type's parameters (flat or under ``params``). A ``why`` key (as
      returned by ``best_offline_provider``) is ignored.
    """
    if spec is None or isinstance(spec, RelDepthProvider):
        return spec
    if isinstance(spec, str):
        s = spec.strip()
        if s.lower() in ("none", "off", ""):
            return None
        if s.lower() == "auto":
            from .auto import best_offline_provider

            return make_reldepth(best_offline_provider())
        if s in RELDEPTH:
            return make_reldepth({"type": s})
        return make_reldepth(_spec_from_string(s))
    if not isinstance(spec, dict):
        raise ConfigError(f"relative-depth spec must be a name or a table/dict, got {type(spec).__name__}: {spec!r}")
    spec = dict(spec)
    spec.pop("why", None)
    kind = spec.pop("type", None)
    if kind is None:
        raise ConfigError(f"relative-depth spec {spec!r} needs a 'type' (one of {RELDEPTH.names()})")
    if str(kind).lower() == "none":
        return None
    return RELDEPTH.build(kind, spec, kind)


def _model_factory(model, **params) -> RelDepthProvider:
    """Type ``"model"``: a registry name or model path, dispatched to ``onnx`` / ``tflite``."""
    from ..models.registry import MODEL_TYPES_BY_SUFFIX, get_entry, registry_names

    if str(model) in registry_names():
        kind = get_entry(str(model))["type"]
    else:
        kind = MODEL_TYPES_BY_SUFFIX.get(Path(str(model)).suffix.lower())
        if kind is None:
            return make_reldepth(dict(_spec_from_string(str(model)), **params))
    return RELDEPTH.get(kind)(model=model, **params)


RELDEPTH.register("model", _model_factory, description="a registry name or model path (picks onnx / tflite)")


def _spec_from_string(s: str) -> dict:
    from ..models.registry import MODEL_TYPES_BY_SUFFIX, get_entry, registry_names

    p = Path(s).expanduser()
    if s in registry_names():
        return {"type": get_entry(s)["type"], "model": s}
    if p.is_dir():
        return {"type": "files", "root": str(p)}
    if p.suffix.lower() in MODEL_TYPES_BY_SUFFIX:
        return {"type": MODEL_TYPES_BY_SUFFIX[p.suffix.lower()], "model": str(p)}
    known = ["simulated", "none", "auto"] + registry_names()
    raise ConfigError(f"relative-depth spec '{s}' is neither a provider ({', '.join(known)}), "
                      f"a folder of prior files, nor a .onnx/.tflite model path")
