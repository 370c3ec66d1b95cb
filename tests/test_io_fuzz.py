"""Fuzz every reader with random and mutated bytes: only FormatError may come out.

Any returned array must have the documented dtype and shape rank, and its values must follow the
reader's convention: a KITTI PNG equals OpenCV's own decode / 256 (0 = NaN), a scaled PNG its raw
values / scale with the invalid value and 0 as NaN, ``.npy``/``.npz`` what numpy loads, and a
disparity from ``read_disparity`` is finite and >= 0 or NaN (never inf, never negative).
Hypothesis is derandomised: the same examples on every run.
"""
import io
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from confbench.errors import FormatError
from confbench.io import (read_disparity, read_image, read_kitti_png, read_mask, read_npy, read_npz, read_pfm,
                          read_scaled_png, read_tiff)

_RNG = np.random.default_rng(1)
_D = _RNG.uniform(1, 90, (6, 7)).astype(np.float32)


def _png16():
    return cv2.imencode(".png", (_D * 256).astype(np.uint16))[1].tobytes()


def _png8rgb():
    return cv2.imencode(".png", (_D[..., None] * [1, 2, 3]).astype(np.uint8))[1].tobytes()


def _pfm():
    return b"Pf\n7 6\n-1.0\n" + np.ascontiguousarray(_D[::-1], "<f4").tobytes()


def _npy():
    b = io.BytesIO()
    np.save(b, _D)
    return b.getvalue()


def _npz():
    b = io.BytesIO()
    np.savez(b, disparity=_D, other=_D[:2])
    return b.getvalue()


def _tif():
    return cv2.imencode(".tiff", _D)[1].tobytes()


SEEDS = {".pfm": _pfm(), ".png": _png16(), ".npy": _npy(), ".npz": _npz(), ".tif": _tif()}
SEEDS_RGB = _png8rgb()

# reader, suffix, result check (ndim allowed, dtype)
READERS = [
    (read_pfm, ".pfm", ((2, 3), np.float32)),
    (read_kitti_png, ".png", ((2,), np.float32)),
    (lambda p: read_scaled_png(p, 4.0, invalid=7), ".png", ((2,), np.float32)),
    (read_npy, ".npy", (None, None)),
    (read_npz, ".npz", (None, None)),
    (read_tiff, ".tif", ((2,), np.float32)),
    (read_image, ".png", ((3,), np.uint8)),
    (read_mask, ".png", ((2,), np.bool_)),
    (lambda p: read_mask(p, fmt="kitti-valid"), ".png", ((2,), np.bool_)),
    (lambda p: read_mask(p, fmt="npy"), ".npy", ((2,), np.bool_)),
    (read_disparity, ".pfm", ((2,), np.float32)),
    (read_disparity, ".png", ((2,), np.float32)),
    (read_disparity, ".npy", ((2,), np.float32)),
    (read_disparity, ".npz", ((2,), np.float32)),
    (read_disparity, ".tif", ((2,), np.float32)),
]

_TMP = tempfile.TemporaryDirectory()


@st.composite
def mutated(draw, seed: bytes):
    b = bytearray(seed)
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["flip", "trunc", "insert", "delete", "header"]))
        if not b:
            break
        i = draw(st.integers(0, len(b) - 1))
        if op == "flip":
            b[i] = draw(st.integers(0, 255))
        elif op == "trunc":
            del b[i:]
        elif op == "insert":
            b[i:i] = draw(st.binary(min_size=1, max_size=8))
        elif op == "delete":
            del b[i:i + draw(st.integers(1, 8))]
        else:  # mutate inside the first 64 bytes (headers)
            j = min(i, 63, len(b) - 1)
            b[j] = draw(st.integers(0, 255))
    return bytes(b)


def _oracle(k, p, out):
    """Value checks against an independent decode (OpenCV / numpy), by reader."""
    reader = READERS[k][0]
    if k in (1, 2):  # KITTI / scaled PNG: the raw uint16 OpenCV decodes, scaled
        raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if raw is not None and raw.ndim == 2 and raw.dtype == np.uint16:
            scale, bad = (256.0, ()) if k == 1 else (4.0, (7,))
            inval = (raw == 0) | np.isin(raw, bad)
            exp = np.where(inval, np.nan, raw.astype(np.float64) / scale).astype(np.float32)
            np.testing.assert_array_equal(out, exp)
    elif reader is read_npy:
        ref = np.load(p, allow_pickle=False)
        np.testing.assert_array_equal(out, ref)
    if reader is read_disparity:
        fin = out[~np.isnan(out)]
        assert np.isfinite(fin).all() and (fin >= 0).all(), "a disparity is NaN or finite >= 0"


def _check(reader, suffix, spec, data, n):
    p = Path(_TMP.name) / f"f{n}{suffix}"
    p.write_bytes(data)
    try:
        out = reader(p)
    except FormatError:
        return
    _oracle(n, p, out)
    ndims, dtype = spec
    assert isinstance(out, np.ndarray)
    if ndims is not None:
        assert out.ndim in ndims, out.shape
        assert out.dtype == dtype
        assert out.size > 0
        if ndims == (3,):
            assert out.shape[2] == 3
    else:
        assert out.dtype.kind in "biuf"


@pytest.mark.parametrize("k", range(len(READERS)))
@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True,
          database=None)
@given(data=st.data())
def test_reader_fuzz(k, data):
    reader, suffix, spec = READERS[k]
    seed = SEEDS[suffix]
    choice = data.draw(st.integers(0, 3))
    if choice == 0:
        blob = data.draw(st.binary(max_size=200))
    elif choice == 1:
        blob = data.draw(mutated(SEEDS_RGB if suffix == ".png" else seed))
    else:
        blob = data.draw(mutated(seed))
    _check(reader, suffix, spec, blob, k)


def test_seeds_are_valid():
    """The un-mutated seeds decode, so mutations start from real files."""
    for suffix, blob in SEEDS.items():
        p = Path(_TMP.name) / f"seed{suffix}"
        p.write_bytes(blob)
        np.testing.assert_allclose(read_disparity(p), _D, atol=1 / 256)
