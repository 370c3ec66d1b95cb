"""Disparity maps in any supported format -> float32 (H, W) pixels, NaN = invalid.

``fmt`` values:

======== =====================================================================
pfm      PFM float map (1 channel; a 3-channel PF is refused)
kitti    uint16 PNG, value / 256, 0 invalid (``scale`` must stay 1)
png      8/16-bit integer PNG or TIFF, value / ``scale``; raw 0 and raw
         ``invalid`` are invalid (KITTI 2012 whole-pixel predictions:
         ``fmt="png", scale=1, invalid=65535``)
npy/npz  float (or integer) arrays; npz: the only array, else key
         ``disparity``/``disp``, else the first
tiff     single-channel TIFF, value / ``scale`` (integer TIFFs with
         ``scale`` = 1 are taken as pixels)
auto     from the suffix: .pfm -> pfm; .png -> **kitti** unless ``scale`` != 1
         or ``invalid`` is given, then png; .npy/.npz; .tif/.tiff -> tiff
======== =====================================================================

For every format: the raw value equal to ``invalid`` becomes NaN, the value is
divided by ``scale``, ``negate`` flips the sign (RAFT-style maps store
negative disparity), then non-finite and ``<= 0`` values become NaN
(MiddEval3/ETH3D store +inf for unknown). A map whose valid values are all
negative raises FormatError suggesting ``negate=True`` (``--negate``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .files import positive_scale
from ..errors import ConfigError, FormatError

FORMATS = ("auto", "pfm", "kitti", "png", "npy", "npz", "tiff")
SUFFIXES = {".pfm": "pfm", ".png": "kitti", ".npy": "npy", ".npz": "npz", ".tif": "tiff", ".tiff": "tiff"}
#: suffixes each explicit format may have on disk
FORMAT_SUFFIXES = {"pfm": (".pfm",), "kitti": (".png",), "png": (".png", ".tif", ".tiff"),
                   "npy": (".npy",), "npz": (".npz",), "tiff": (".tif", ".tiff"),
                   "auto": tuple(SUFFIXES)}


def resolve_format(path, fmt: str = "auto", scale: float = 1.0, invalid=None) -> str:
    """The concrete format ``read_disparity`` will use for ``path`` (see the module table)."""
    if fmt not in FORMATS:
        raise ConfigError(f"unknown disparity format '{fmt}'; known: {', '.join(FORMATS)}")
    if fmt != "auto":
        return fmt
    suf = Path(path).suffix.lower()
    if suf not in SUFFIXES:
        raise FormatError(path, f"cannot tell the disparity format from suffix '{suf}'; "
                                f"expected one of {', '.join(SUFFIXES)} or an explicit fmt")
    f = SUFFIXES[suf]
    if f == "kitti" and (float(scale) != 1.0 or invalid is not None):
        f = "png"
    return f


def decode_raw(path, fmt: str, scale: float = 1.0, invalid=None, zero_invalid: bool = True) -> np.ndarray:
    """Decode to float32 (H, W) = raw / scale, raw ``invalid`` -> NaN; no sign/positivity rules."""
    from .arrays import as_2d, read_array, read_tiff
    from .pfm import read_pfm
    from .png import read_kitti_png, read_scaled_png

    scale = positive_scale(scale)
    fmt = resolve_format(path, fmt, scale, invalid)
    if fmt == "kitti":
        if scale != 1.0 or invalid is not None:
            raise ConfigError(f"{path}: fmt 'kitti' is fixed (value/256, 0 invalid); "
                              f"use fmt='png' with scale/invalid for other encodings")
        return read_kitti_png(path)
    if fmt == "png":
        return read_scaled_png(path, scale, invalid, zero_invalid=zero_invalid)
    if fmt == "pfm":
        raw = read_pfm(path)
        if raw.ndim != 2:
            raise FormatError(path, f"PFM has {raw.shape[2]} channels (PF), expected a 1-channel (Pf) disparity map")
    elif fmt in ("npy", "npz"):
        if Path(path).suffix.lower() not in (".npy", ".npz"):
            from .arrays import read_npy, read_npz
            raw = (read_npy(path) if fmt == "npy" else read_npz(path)).astype(np.float32)
        else:
            raw = read_array(path)
        raw = as_2d(path, raw)
    else:  # tiff
        raw = read_tiff(path)
    out = raw.astype(np.float32, copy=True)
    if invalid is not None:
        out[raw == np.float32(invalid)] = np.nan
    if scale != 1.0:
        out /= np.float32(scale)
    return out


def read_disparity(path, fmt: str = "auto", scale: float = 1.0, invalid=None, negate: bool = False) -> np.ndarray:
    """Read a disparity map: float32 (H, W), positive pixels, NaN = invalid (rules in the module docstring)."""
    return decode_disparity(path, fmt, scale, invalid, negate)[0]


def decode_disparity(path, fmt: str = "auto", scale: float = 1.0, invalid=None, negate: bool = False):
    """:func:`read_disparity` and the share of its finite non-zero values that were negative
    (0.0 for a clean map; those pixels are NaN in the map): ``(disparity, negative_share)``."""
    d = decode_raw(path, fmt, scale, invalid)
    if negate:
        np.negative(d, out=d)
    fin = np.isfinite(d)
    nz = fin & (d != 0)
    n_nz = int(nz.sum())
    n_neg = int((nz & (d < 0)).sum())
    if n_nz and n_neg == n_nz:
        if negate:
            raise FormatError(path, "every valid disparity is negative after negation; "
                                    "the map already stores positive values, drop negate=True / --negate")
        raise FormatError(path, "every valid disparity is negative (a RAFT-style flow-x map?); "
                                "read it with negate=True (--negate)")
    d[~fin | ~(d > 0)] = np.nan
    return d, (n_neg / n_nz if n_nz else 0.0)


def write_disparity(path, disp) -> None:
    """Write float32 (H, W) disparity by suffix, atomically.

    ``.pfm``: little-endian PFM, invalid (NaN/<=0) stored as +inf (MiddEval3
    convention); ``.png``: KITTI uint16 (see :func:`~confbench.io.png.encode_kitti`);
    ``.npy``: float32 with NaN for invalid.
    """
    import io as _io

    from .files import atomic_write_bytes
    from .pfm import write_pfm
    from .png import write_kitti_png

    d = np.asarray(disp, dtype=np.float32)
    if d.ndim != 2 or d.size == 0:
        raise FormatError(path, f"cannot write an array of shape {d.shape} as a disparity map: expected (H, W)")
    suf = Path(path).suffix.lower()
    bad = ~np.isfinite(d) | ~(d > 0)
    if suf == ".pfm":
        out = d.copy()
        out[bad] = np.inf
        write_pfm(path, out)
    elif suf == ".png":
        write_kitti_png(path, d)
    elif suf == ".npy":
        out = d.copy()
        out[bad] = np.nan
        buf = _io.BytesIO()
        np.save(buf, out)
        atomic_write_bytes(path, buf.getvalue())
    else:
        raise FormatError(path, f"cannot write disparity with suffix '{suf}'; expected .pfm, .png or .npy")
