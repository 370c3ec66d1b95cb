"""The ``files`` input kind: a user's own predictions on disk.

Files are found and decoded by :class:`~confbench.io.layout.FileLayout`
(naming rules: ``<root>/<frame_id>.{pfm,png,npy,...}``, KITTI / MiddEval3 /
ETH3D submission layouts, ``pattern``; decoding: ``fmt``, ``scale``,
``invalid``, ``negate``), so colour-mapped PNGs and all-negative (RAFT-style)
maps are refused by the readers with a message naming the file.

Spec keys (``make_input({...})``)::

    name        label in tables (default "files")
    root        folder of left-view predictions (required)
    fmt, scale, invalid, negate, pattern     decoding / naming (FileLayout)
    crop        undo a network's padding: none (default), auto, top-right, split, split-bottom,
                bottom-right (:mod:`confbench.inputs.padding`; applied to the right view too)
    result_name MiddEval3 ``disp0<result_name>.pfm`` when a folder holds several
    right_root, right_pattern   right-view predictions, same naming and decoding
    stack_root  folder of ``<frame_id>_stack.npy`` or ``<frame_id>_s0..s3.*``
                (default: look in ``root``; absent there = no stack)
    cost_root   folder of ``<frame_id>.npy`` matching-cost volumes, float (D, H, W) with
                ``[d, y, x]`` = cost of left (y, x) vs right (y, x - d); read only when a
                method needs ``cost_volume``
    cost_orientation  ``"cost"`` (lower = better match, the default) or ``"similarity"``
                (higher = better: negated on reading)

Checks per frame, each an :class:`~confbench.errors.InputError` naming the
file (the runner turns them into counted skips; ``--skip-missing``): no file
for the frame (every path tried is listed), a map whose size differs from the
frame's left image (or GT when the dataset has no images), a map with no valid
pixel, a stack of the wrong size, a missing stack when ``stack_root`` was
given explicitly, a missing right map when ``right_root`` was given.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional, Tuple

import numpy as np

from ..errors import ConfigError, InputError
from ..frame import Frame
from .base import INPUTS, InputMaps, InputSource


def frame_shape(frame: Frame) -> Optional[Tuple[int, int]]:
    """(H, W) a frame's maps must have: the left image's (header only), else the GT's, else None."""
    if frame.left_path is not None:
        from ..io.images import image_size

        return tuple(image_size(frame.left_path))
    if frame.gt is not None:
        return tuple(frame.load_gt().shape)
    return None


def _hw(shape) -> str:
    return f"{shape[0]}x{shape[1]}"


class FileSource(InputSource):
    """Predictions a user laid out on disk (see the module docstring for the spec keys)."""

    kind = "files"

    def __init__(self, name: Optional[str] = None, root=None, *, fmt: str = "auto", scale: float = 1.0,
                 invalid=None, negate: bool = False, pattern: Optional[str] = None,
                 result_name: Optional[str] = None, right_root=None, right_pattern: Optional[str] = None,
                 stack_root=None, cost_root=None, cost_orientation: str = "cost", crop: str = "none"):
        from .padding import check_choice
        from ..io.layout import FileLayout

        self.name = name or "files"
        if root is None:
            raise ConfigError(f"input '{self.name}' (type files) needs a 'root' folder of predictions")
        self.root = Path(root)
        for label, r in (("root", self.root), ("right_root", right_root), ("stack_root", stack_root),
                         ("cost_root", cost_root)):
            if r is not None and not Path(r).is_dir():
                raise ConfigError(f"input '{self.name}': {label} {r} does not exist or is not a folder")
        opts = dict(fmt=fmt, scale=scale, invalid=invalid, negate=negate)
        self.crop = check_choice(crop, f"input '{self.name}'")
        self.options = dict(opts, pattern=pattern, result_name=result_name, crop=crop)
        self.layout = FileLayout(self.root, pattern=pattern, name=result_name, kind="disparity", **opts)
        self.right_root = Path(right_root) if right_root is not None else None
        self.right_layout = None
        if self.right_root is not None:
            self.right_layout = FileLayout(self.right_root, pattern=right_pattern or pattern, name=result_name,
                                           kind="right disparity", **opts)
        self.stack_root = Path(stack_root) if stack_root is not None else None
        self.stack_layout = FileLayout(self.stack_root or self.root, kind="disparity", **opts)
        if cost_orientation not in ("cost", "similarity"):
            raise ConfigError(f"input '{self.name}': cost_orientation must be 'cost' or 'similarity', "
                              f"got {cost_orientation!r}")
        self.cost_root = Path(cost_root) if cost_root is not None else None
        self.cost_orientation = cost_orientation
        self.cost_layout = (FileLayout(self.cost_root, fmt="npy", kind="cost volume")
                            if self.cost_root is not None else None)

    def data_files(self, frame: Frame) -> dict:
        """The files :meth:`provide` reads for ``frame`` (name -> path), for result keys."""
        from .predictions import stack_files

        out = {"disparity": self.layout.find(frame)}
        if self.right_layout is not None:
            out["right"] = self.right_layout.find(frame)
        for i, p in enumerate(stack_files(frame, self.stack_layout)):
            out[f"stack{i}"] = p
        if self.cost_layout is not None:
            out["cost_volume"] = self.cost_layout.find(frame)
        return out

    def uncrop(self, d: np.ndarray, frame: Frame, shape, path, kind: str = "disparity") -> np.ndarray:
        """``d`` with the network's padding removed (``crop``); a size it does not explain raises
        InputError naming the file, both sizes and, when it is padding, the option that fixes it."""
        from .padding import advice, choose, unpad

        if shape is None or tuple(d.shape) == tuple(shape):
            return d
        if self.crop == "auto":
            if frame.gt is None:
                raise InputError(f"{path}: crop=auto needs the frame's GT to choose; name the convention "
                                 f"(crop=top-right | split | split-bottom | bottom-right)")
            conv, _ = choose(d, frame.load_gt(), str(path))
            return unpad(d, shape, conv, str(path))
        if self.crop != "none":
            return unpad(d, shape, self.crop, str(path))
        raise InputError(f"{path}: {kind} is {_hw(d.shape)} but frame {frame.dataset}/{frame.frame_id} "
                         f"is {_hw(shape)} (its left image / GT); predictions must be at the frame's resolution"
                         + advice(d.shape, shape))

    def _read(self, layout, frame: Frame, shape, checks: Optional[dict] = None) -> Tuple[np.ndarray, Path]:
        path = layout.find(frame)
        d, seen = layout.read_checked(path)
        if checks is not None:
            checks.update(seen)
        d = self.uncrop(d, frame, shape, path, layout.kind)
        if not np.isfinite(d).any():
            raise InputError(f"{path}: {layout.kind} for frame {frame.frame_id} has no valid pixel (all NaN, "
                             f"non-finite or <= 0 after decoding with fmt={layout.fmt}, scale={layout.scale}, "
                             f"invalid={layout.invalid})")
        return d, path

    def provide(self, frame: Frame, cache_dir: Optional[Path] = None, needs=None) -> InputMaps:
        """Read the frame's maps (``cache_dir`` is ignored: files need no cache); the cost volume
        only when ``needs`` (the methods' needs) asks for it."""
        from .predictions import find_stack

        shape = frame_shape(frame)
        checks: dict = {}
        disp, path = self._read(self.layout, frame, shape, checks)
        if shape is None:
            shape = disp.shape
        files = {"disparity": str(path)}
        right = None
        if self.right_layout is not None:
            right, rpath = self._read(self.right_layout, frame, shape)
            files["right"] = str(rpath)
        stack = find_stack(frame, self.stack_layout)
        if stack is None and self.stack_root is not None:
            raise InputError(f"no stack for frame {frame.frame_id} under {self.stack_root} "
                             f"(expected {frame.frame_id}_stack.npy or {frame.frame_id}_s0..s3.<pfm|png|npy>)")
        if stack is not None:
            if stack.shape != (4,) + tuple(shape):
                raise InputError(f"stack for frame {frame.frame_id} under {self.stack_layout.root} has shape "
                                 f"{stack.shape}, expected (4, {shape[0]}, {shape[1]})")
            files["stack"] = str(self.stack_layout.root)
        cost = None
        if self.cost_layout is not None and needs is not None and "cost_volume" in needs:
            cost, cpath = self._read_cost(frame, shape)
            files["cost_volume"] = str(cpath)
        return InputMaps(disparity=disp, right_disparity=right, stack=stack, cost_volume=cost, files=files,
                         checks=checks)

    def _read_cost(self, frame: Frame, shape) -> Tuple[np.ndarray, Path]:
        from ..io.arrays import read_npy

        path = self.cost_layout.find(frame)
        vol = np.asarray(read_npy(path), dtype=np.float32)
        if vol.ndim != 3 or tuple(vol.shape[1:]) != tuple(shape):
            raise InputError(f"{path}: cost volume has shape {vol.shape}, expected (D, {shape[0]}, {shape[1]}) "
                             f"for frame {frame.frame_id} ([d, y, x] = cost of left (y, x) vs right (y, x - d))")
        if self.cost_orientation == "similarity":
            np.negative(vol, out=vol)
        vol[np.isnan(vol)] = np.inf
        return vol, path

    def describe(self) -> dict:
        return {"name": self.name, "type": self.kind, "root": str(self.root), "params": dict(self.options),
                "right_root": str(self.right_root) if self.right_root else None,
                "stack_root": str(self.stack_root) if self.stack_root else None,
                "cost_root": str(self.cost_root) if self.cost_root else None,
                "cost_orientation": self.cost_orientation}


def _make_files(name=None, **params) -> FileSource:
    """Build the 'files' input source (see FileSource)."""
    import inspect

    known = [k for k in inspect.signature(FileSource.__init__).parameters if k not in ("self", "name")]
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise ConfigError(f"input '{name or 'files'}' (type files): unknown key(s) {unknown}; known: {known}")
    return FileSource(name, **params)


INPUTS.register("files", _make_files, description="a user's predictions on disk (FileLayout naming)")
