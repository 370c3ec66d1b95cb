"""Whole-file reads, atomic writes and the scale check shared by every reader and writer."""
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
