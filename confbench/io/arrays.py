"""NumPy ``.npy`` / ``.npz`` and float TIFF readers.

The .npy parser checks the header's shape against the file size before
allocating anything, so a corrupt header cannot trigger a huge allocation;
pickled (object) arrays are refused.
"""
from __future__ import annotations

import io
import zipfile

import numpy as np
from numpy.lib import format as npformat

from ..errors import FormatError
from .files import read_bytes

#: npz keys tried in order when a file holds several arrays
NPZ_KEYS = ("disparity", "disp")
_MAX_MEMBER = 1 << 31


def _parse_npy(path, buf: bytes) -> np.ndarray:
    fh = io.BytesIO(buf)
    try:
        version = npformat.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = npformat.read_array_header_1_0(fh)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = npformat.read_array_header_2_0(fh)
        else:
            raise ValueError(f"unsupported .npy version {version}")
    except FormatError:
        raise
    except Exception as exc:
        raise FormatError(path, f"not a valid .npy file ({str(exc)[:200]})") from None
    if dtype.hasobject or dtype.kind not in "biuf" or dtype.fields is not None or dtype.subdtype is not None:
        raise FormatError(path, f"array dtype {dtype} is not a real number type")
    if any(int(s) < 0 for s in shape):
        raise FormatError(path, f".npy header has a negative dimension in shape {shape}")
    n = 1
    for s in shape:
        n *= int(s)
    need = n * dtype.itemsize
    have = len(buf) - fh.tell()
    if have < need:
        raise FormatError(path, f".npy data truncated: {have} bytes for shape {shape} {dtype}, expected {need}")
    arr = np.frombuffer(buf, dtype=dtype, count=n, offset=fh.tell())
    return arr.reshape(shape, order="F" if fortran else "C")


def read_npy(path) -> np.ndarray:
    """Read a .npy array of real numbers (any shape) without pickle; returns a writable copy."""
    return np.array(_parse_npy(path, read_bytes(path)))


def read_npz(path, keys=NPZ_KEYS) -> np.ndarray:
    """Read one array from a .npz: the only array, else the first of ``keys`` present, else the first stored."""
    buf = read_bytes(path)
    try:
        zf = zipfile.ZipFile(io.BytesIO(buf))
        infos = [i for i in zf.infolist() if i.filename.endswith(".npy")]
    except Exception as exc:
        raise FormatError(path, f"not a valid .npz (zip) file ({str(exc)[:200]})") from None
    if not infos:
        raise FormatError(path, "the .npz holds no arrays")
    names = {i.filename[:-4]: i for i in infos}
    pick = infos[0]
    if len(infos) > 1:
        for k in keys:
            if k in names:
                pick = names[k]
                break
    if pick.file_size > _MAX_MEMBER:
        raise FormatError(path, f"array '{pick.filename}' is {pick.file_size} bytes, over the limit")
    try:
        member = zf.read(pick)
    except Exception as exc:
        raise FormatError(path, f"cannot read array '{pick.filename[:-4]}' from the .npz ({str(exc)[:200]})") from None
    return np.array(_parse_npy(f"{path}[{pick.filename[:-4]}]", member))


def read_tiff(path) -> np.ndarray:
    """Read a single-channel TIFF (float or integer) as float32 values, unscaled."""
    from .png import imdecode_unchanged, single_channel

    img = single_channel(path, imdecode_unchanged(path))
    if img.dtype.kind not in "uif":
        raise FormatError(path, f"unsupported TIFF sample type {img.dtype}")
    return img.astype(np.float32)


def read_array(path, keys=NPZ_KEYS) -> np.ndarray:
    """A float32 array from .npy or .npz (by suffix), any shape."""
    from pathlib import Path

    suf = Path(path).suffix.lower()
    if suf == ".npz":
        a = read_npz(path, keys)
    elif suf == ".npy":
        a = read_npy(path)
    else:
        raise FormatError(path, f"unknown array suffix '{suf}', expected .npy or .npz")
    return a.astype(np.float32)


def as_2d(path, a: np.ndarray) -> np.ndarray:
    """Squeeze singleton axes so a map is (H, W): accepts (H,W), (1,H,W), (H,W,1), (1,1,H,W)."""
    while a.ndim > 2 and 1 in a.shape:
        ax = 0 if a.shape[0] == 1 else a.ndim - 1 if a.shape[-1] == 1 else None
        if ax is None:
            break
        a = a.squeeze(axis=ax)
    if a.ndim != 2 or a.size == 0:
        raise FormatError(path, f"array has shape {a.shape}, expected a single (H, W) map")
    return a
