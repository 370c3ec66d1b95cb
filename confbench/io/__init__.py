"""File readers and writers.

Every reader raises :class:`~confbench.errors.FormatError` (naming the file
and the problem) for anything it cannot decode; no other exception escapes
for bad bytes. Writers are atomic: they write a temporary file next to the
target and ``os.replace`` it.

Modules: :mod:`.pfm` (PFM), :mod:`.png` (KITTI uint16 and scaled integer
PNG/TIFF), :mod:`.arrays` (npy/npz/float TIFF), :mod:`.images` (RGB images),
:mod:`.masks` (bool masks), :mod:`.disparity` (format dispatch + disparity
conventions).
"""
from __future__ import annotations

from pathlib import Path


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :mod:`confbench.atomic`); returns the path."""
    from ..atomic import atomic_write_bytes as _write

    _write(path, data)
    return Path(path)


def positive_scale(scale) -> float:
    """``scale`` as a finite positive float (raw units per unit of the decoded value), else ConfigError."""
    import math

    from ..errors import ConfigError

    try:
        scale = float(scale)
    except (TypeError, ValueError):
        raise ConfigError(f"scale must be a number, got {scale!r}") from None
    if not math.isfinite(scale) or scale <= 0:
        raise ConfigError(f"scale must be a positive number, got {scale}")
    return scale


def read_bytes(path, limit: int = 1 << 31) -> bytes:
    """Read a whole file; missing/unreadable/oversized files raise FormatError."""
    from ..errors import FormatError

    p = Path(path)
    try:
        size = p.stat().st_size
        if size > limit:
            raise FormatError(p, f"file is {size} bytes, more than the {limit}-byte limit")
        with open(p, "rb") as fh:
            return fh.read()
    except FileNotFoundError:
        raise FormatError(p, "file not found") from None
    except IsADirectoryError:
        raise FormatError(p, "is a folder, expected a file") from None
    except OSError as exc:
        raise FormatError(p, f"cannot read file ({exc.strerror or exc})") from None


from .pfm import read_pfm, write_pfm  # noqa: E402
from .png import read_kitti_png, read_scaled_png, write_kitti_png  # noqa: E402
from .arrays import read_array, read_npy, read_npz, read_tiff  # noqa: E402
from .images import image_size, read_image  # noqa: E402
from .masks import read_mask  # noqa: E402
from .disparity import read_disparity, write_disparity  # noqa: E402

__all__ = ["atomic_write_bytes", "read_bytes", "read_pfm", "write_pfm", "read_kitti_png",
           "read_scaled_png", "write_kitti_png", "read_array", "read_npy", "read_npz", "read_tiff",
           "image_size", "read_image", "read_mask", "read_disparity", "write_disparity"]
