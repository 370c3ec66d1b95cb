"""Helpers over :class:`~confbench.io.layout.FileLayout` for the ``files`` input: a prediction with
its checks, multi-scale stacks, the frames a layout has no file for."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional, Sequence

import numpy as np

from ..errors import InputError
from ..frame import Frame
from ..io.disparity import read_disparity
from ..io.layout import SUFFIXES, FileLayout, hw  # noqa: F401  (FileLayout: re-exported for the files input)


def load_prediction(frame: Frame, layout: FileLayout, expect_shape) -> np.ndarray:
    """``layout.load`` plus a check that the map has at least one valid pixel (else InputError)."""
    d = layout.load(frame, expect_shape)
    if not np.isfinite(d).any():
        raise InputError(f"{layout.find(frame)}: {layout.kind} for frame {frame.frame_id} has no valid pixel "
                         f"(all NaN, non-finite or <= 0 after decoding with fmt={layout.fmt}, scale={layout.scale})")
    return d


def stack_files(frame: Frame, layout: FileLayout) -> List[Path]:
    """The files :func:`find_stack` would read for ``frame`` (``[]`` when there is no stack)."""
    fid, r = frame.frame_id, layout.root
    if (r / f"{fid}_stack.npy").is_file():
        return [r / f"{fid}_stack.npy"]
    return [r / f"{fid}_s{k}{s}" for k in range(4) for s in SUFFIXES
            if (r / f"{fid}_s{k}{s}").is_file() and layout._ok(r / f"{fid}_s{k}{s}")]


def find_stack(frame: Frame, layout: FileLayout) -> Optional[np.ndarray]:
    """The (4, H, W) multi-scale stack of ``frame`` or None when there is none.

    Looks for ``<root>/<frame_id>_stack.npy`` of shape (4, H, W) (also
    (1, 4, H, W) or channel-last (H, W, 4)), else ``<root>/<frame_id>_s0..s3.<ext>``
    (all four; each read with the layout's options, full-resolution pixels).
    An incomplete set or a mis-shaped stack raises InputError.
    """
    from ..io.arrays import read_npy

    fid, r = frame.frame_id, layout.root
    sp = r / f"{fid}_stack.npy"
    if sp.is_file():
        a = read_npy(sp).astype(np.float32)
        if a.ndim == 4 and a.shape[:2] == (1, 4):
            a = a[0]
        elif a.ndim == 3 and a.shape[0] != 4 and a.shape[2] == 4:
            a = np.ascontiguousarray(np.moveaxis(a, 2, 0))  # (H, W, 4) channel-last
        if a.ndim != 3 or a.shape[0] != 4:
            raise InputError(f"{sp}: stack has shape {a.shape}, expected (4, H, W) for frame {fid}")
        a[~np.isfinite(a) | ~(a > 0)] = np.nan
        return a
    levels = []
    for k in range(4):
        hit = [r / f"{fid}_s{k}{s}" for s in SUFFIXES if (r / f"{fid}_s{k}{s}").is_file() and layout._ok(r / f"{fid}_s{k}{s}")]
        levels.append(hit[0] if hit else None)
    if all(p is None for p in levels):
        return None
    if any(p is None for p in levels):
        missing = [f"{fid}_s{k}.*" for k, p in enumerate(levels) if p is None]
        raise InputError(f"incomplete stack for frame {fid} under {r}: missing {', '.join(missing)}")
    maps = [read_disparity(p, fmt=layout.fmt, scale=layout.scale, invalid=layout.invalid, negate=layout.negate)
            for p in levels]
    if len({m.shape for m in maps}) != 1:
        raise InputError(f"stack levels for frame {fid} under {r} differ in size: "
                         f"{', '.join(f'{p.name} {hw(m.shape)}' for p, m in zip(levels, maps))}")
    return np.stack(maps).astype(np.float32)


def missing_report(frames: Sequence[Frame], layout: FileLayout) -> List[str]:
    """One line per frame whose file cannot be found (for ``--skip-missing`` reporting)."""
    out = []
    for f in frames:
        try:
            layout.find(f)
        except InputError as exc:
            out.append(str(exc))
    return out
