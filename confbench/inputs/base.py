"""Input disparity sources: where the disparity map to be judged comes from.

An *input source* turns a :class:`~confbench.frame.Frame` into
:class:`InputMaps`: the left-view disparity the confidence methods judge,
optionally the right-view disparity (for left-right consistency measures) and
the multi-scale stack (for SEDNet's uncertainty head).

Built-in kinds (registry :data:`INPUTS`):

* ``"sgbm"`` / ``"bm"``: OpenCV's semi-global / block matcher computed on the
  fly (:mod:`confbench.inputs.matchers`), cached on disk when the runner
  gives a ``cache_dir`` (:mod:`confbench.inputs.cache`);
* ``"files"``: a user's predictions laid out on disk
  (:mod:`confbench.inputs.files`).

Conventions (see :mod:`confbench.frame`): every map is float32 (H, W) at the
frame's resolution, in pixels, positive, NaN = invalid; the stack is
(4, H, W) with levels full, 1/2, 1/4, 1/8, each upsampled to full size and
expressed in full-resolution pixels.

``make_input`` builds a source from a config spec::

    make_input("sgbm")
    make_input({"type": "sgbm", "name": "sgbm-bs7", "block_size": 7})
    make_input({"name": "IGEV-Stereo", "type": "files", "root": "preds/igev",
                "fmt": "kitti", "right_root": "preds/igev_right"})
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import FrozenSet, Any, Dict, Optional

import numpy as np

from ..errors import ConfigError
from ..frame import Frame
from ..registry import Registry

#: input-source factories: ``INPUTS.get(kind)(name=..., **params) -> InputSource``
INPUTS = Registry("input disparity source", entry_point_group="confbench.inputs",
                  builtin_modules=[f"confbench.inputs.{m}" for m in ("files", "matchers", "psmnet", "adcensus")])


@dataclass
class InputMaps:
    """The disparity maps an input source provides for one frame.

    ``disparity``: float32 (H, W), left view, pixels, NaN = invalid.
    ``right_disparity``: same for the right view (or None).
    ``stack``: float32 (4, H, W): full, 1/2, 1/4, 1/8 resolution predictions
    upsampled to full size, in full-resolution pixels (or None).
    ``cost_volume`` / ``right_cost_volume``: float32 (D, H, W) matching costs, lower =
    better (conventions in :class:`confbench.frame.Inputs`), or None.
    ``aux``: named float32 (H, W) auxiliary maps (methods ask for ``"aux:<name>"``).
    ``files``: what was read or written, for provenance (name -> path string).
    ``checks``: what reading saw that the run must judge (``negative_share``: the share of the
    prediction's valid values that were negative, see :mod:`confbench.run.sanity`).
    """

    disparity: np.ndarray
    right_disparity: Optional[np.ndarray] = None
    stack: Optional[np.ndarray] = None
    cost_volume: Optional[np.ndarray] = None
    right_cost_volume: Optional[np.ndarray] = None
    aux: Dict[str, np.ndarray] = field(default_factory=dict)
    files: Dict[str, str] = field(default_factory=dict)
    checks: Dict[str, float] = field(default_factory=dict)

    def __post_init__(self):
        self.disparity = np.asarray(self.disparity, dtype=np.float32)
        if self.disparity.ndim != 2:
            raise ValueError(f"disparity must be (H, W), got shape {self.disparity.shape}")
        if self.right_disparity is not None:
            self.right_disparity = np.asarray(self.right_disparity, dtype=np.float32)
        if self.stack is not None:
            self.stack = np.asarray(self.stack, dtype=np.float32)
        h, w = self.disparity.shape
        for name in ("cost_volume", "right_cost_volume"):
            v = getattr(self, name)
            if v is not None:
                v = np.asarray(v, dtype=np.float32)
                if v.ndim != 3 or v.shape[1:] != (h, w):
                    raise ValueError(f"{name} must be (D, {h}, {w}), got shape {v.shape}")
                setattr(self, name, v)
        for k, v in list(self.aux.items()):
            v = np.asarray(v, dtype=np.float32)
            if v.shape != (h, w):
                raise ValueError(f"auxiliary map '{k}' must be ({h}, {w}), got shape {v.shape}")
            self.aux[k] = v


class InputSource:
    """Base class of input sources: ``provide(frame)`` gives the frame's :class:`InputMaps`.

    ``name`` labels the source in tables and names its cache folder.
    ``cache_dir`` (optional) is where computed sources keep their results so a
    second run reads them back; sources that only read files ignore it.
    """

    name: str = ""
    kind: str = ""

    def provide(self, frame: Frame, cache_dir: Optional[Path] = None,
                needs: Optional[FrozenSet[str]] = None) -> InputMaps:
        """The frame's maps. ``needs``: the names the planned methods need (``cost_volume``,
        ``right_disparity``, ``aux:NAME``, ...; None = everything the source can give), so a
        source computes only what is used; every source must accept it."""
        raise NotImplementedError

    def describe(self) -> dict:
        """Provenance for run.json: ``{"name", "type", "params", ...}``."""
        return {"name": self.name, "type": self.kind}

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"


def make_input(spec: Any) -> InputSource:
    """Build an :class:`InputSource` from a spec.

    ``spec`` is a kind name (``"sgbm"``, ``"bm"``), an existing
    :class:`InputSource` (returned as is) or a dict with ``type`` (the kind;
    defaults to ``name`` when that is a registered kind), ``name`` (the
    label; defaults to the kind) and the kind's parameters, either flat or
    under ``params``.
    """
    if isinstance(spec, InputSource):
        return spec
    if isinstance(spec, str):
        return INPUTS.get(spec)(name=spec)
    if not isinstance(spec, dict):
        raise ConfigError(f"input spec must be a name or a table/dict, got {type(spec).__name__}: {spec!r}")
    spec = dict(spec)
    name = spec.pop("name", None)
    kind = spec.pop("type", None)
    if kind is None:
        if name is not None and name in INPUTS:
            kind = name
        elif "root" in spec:
            kind = "files"
        else:
            raise ConfigError(f"input spec {spec!r} needs a 'type' (one of {INPUTS.names()})")
    return INPUTS.build(kind, {**spec, "name": name or kind}, name or kind)
