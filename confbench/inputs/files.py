"""The ``files`` input kind: a user's own predictions on disk.

Files are found and decoded by :class:`~confbench.inputs.predictions.FileLayout`
(naming rules: ``<root>/<frame_id>.{pfm,png,npy,...}``, KITTI / MiddEval3 /
ETH3D submission layouts, ``pattern``; decoding: ``fmt``, ``scale``,
``invalid``, ``negate``), so colour-mapped PNGs and all-negative (RAFT-style)
maps are refused by the readers with a message naming the file.

Spec keys (``make_input({...})``)::

    name        label in tables (default "files")
    root        folder of left-view predictions (required)
    fmt, scale, invalid, negate, pattern     decoding / naming (FileLayout)
    result_name MiddEval3 ``disp0<result_name>.pfm`` when a folder holds several
    right_root, right_pattern   right-view predictions, same naming and decoding
    stack_root  folder of ``<frame_id>_stack.npy`` or ``<frame_id>_s0..s3.*``
                (default: look in ``root``; absent there = no stack)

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
                 stack_root=None):
        from .predictions import FileLayout

        self.name = name or "files"
        if root is None:
            raise ConfigError(f"input '{self.name}' (type files) needs a 'root' folder of predictions")
        self.root = Path(root)
        for label, r in (("root", self.root), ("right_root", right_root), ("stack_root", stack_root)):
            if r is not None and not Path(r).is_dir():
                raise ConfigError(f"input '{self.name}': {label} {r} does not exist or is not a folder")
        opts = dict(fmt=fmt, scale=scale, invalid=invalid, negate=negate)
        self.options = dict(opts, pattern=pattern, result_name=result_name)
        self.layout = FileLayout(self.root, pattern=pattern, name=result_name, kind="disparity", **opts)
        self.right_root = Path(right_root) if right_root is not None else None
        self.right_layout = None
        if self.right_root is not None:
            self.right_layout = FileLayout(self.right_root, pattern=right_pattern or pattern, name=result_name,
                                           kind="right disparity", **opts)
        self.stack_root = Path(stack_root) if stack_root is not None else None
        self.stack_layout = FileLayout(self.stack_root or self.root, kind="disparity", **opts)

    def _read(self, layout, frame: Frame, shape) -> Tuple[np.ndarray, Path]:
        path = layout.find(frame)
        d = layout.read(path)
        if shape is not None and tuple(d.shape) != tuple(shape):
            raise InputError(f"{path}: {layout.kind} is {_hw(d.shape)} but frame {frame.dataset}/{frame.frame_id} "
                             f"is {_hw(shape)} (its left image / GT); predictions must be at the frame's resolution")
        if not np.isfinite(d).any():
            raise InputError(f"{path}: {layout.kind} for frame {frame.frame_id} has no valid pixel (all NaN, "
                             f"non-finite or <= 0 after decoding with fmt={layout.fmt}, scale={layout.scale}, "
                             f"invalid={layout.invalid})")
        return d, path

    def provide(self, frame: Frame, cache_dir: Optional[Path] = None) -> InputMaps:
        """Read the frame's maps (``cache_dir`` is ignored: files need no cache)."""
        from .predictions import find_stack

        shape = frame_shape(frame)
        disp, path = self._read(self.layout, frame, shape)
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
        return InputMaps(disparity=disp, right_disparity=right, stack=stack, files=files)

    def describe(self) -> dict:
        return {"name": self.name, "type": self.kind, "root": str(self.root), "params": dict(self.options),
                "right_root": str(self.right_root) if self.right_root else None,
                "stack_root": str(self.stack_root) if self.stack_root else None}


def _make_files(name=None, **params) -> FileSource:
    """Build the 'files' input source (see FileSource)."""
    import inspect

    known = [k for k in inspect.signature(FileSource.__init__).parameters if k not in ("self", "name")]
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise ConfigError(f"input '{name or 'files'}' (type files): unknown key(s) {unknown}; known: {known}")
    return FileSource(name, **params)


INPUTS.register("files", _make_files, description="a user's predictions on disk (FileLayout naming)")
