"""Precomputed confidence maps: read per-frame maps from files with a declared orientation.

The ``precomputed`` method (family ``precomputed``) reads
``<root>/<frame_id>.{pfm,png,npy,npz,tif,tiff}`` (frame ids may contain
``/``; other naming rules and ``pattern`` as in
:class:`~confbench.io.layout.FileLayout`, kind ``"confidence"``)
for the frame being evaluated (``inputs.frame_id``). Parameters:

``root``
    folder of the maps (required).
``fmt``
    ``"auto"`` (from the suffix), ``"pfm"``, ``"png"`` (8/16-bit integer
    PNG or TIFF), ``"npy"``, ``"npz"``, ``"tiff"`` (float TIFF).
``scale``
    raw value per unit of confidence: value = raw / scale. Default
    (None): 65535 for 16-bit integer images (the official CCNN outputs store
    confidence x 65535), 255 for 8-bit ones, 1 for float maps.
``invalid``
    a raw value meaning "no confidence" (-> NaN, ranked least confident).
``orientation``
    ``"confidence"`` (higher = more confident, used as is) or
    ``"uncertainty"`` (higher = less confident: negated).
``log``
    the file stores the logarithm of the quantity (e.g. SEDNet's log sigma):
    ``exp`` is applied first (in float64, cast to float32), so the output is
    in sigma units (``-sigma`` for uncertainties). The ranking is unchanged.

Raw values are read without the disparity rules: 0 and negative values are
kept (a disparity reader would turn them into NaN); non-finite values (e.g.
PFM +inf) become NaN. Colour-mapped 8-bit RGB PNGs are refused. The output
is float32 (H, W), higher = more confident.

A configuration can add several named precomputed methods with
:func:`make_precomputed_method` (e.g. ``"SEDNet-official"``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import ConfigError, FormatError, InputError
from ..frame import Frame, Inputs
from .base import METHODS, ConfidenceMethod, get_method, register_method

ORIENTATIONS = ("confidence", "uncertainty")
CONF_FORMATS = ("auto", "pfm", "png", "npy", "npz", "tiff")
_INT_SUFFIXES = (".png", ".tif", ".tiff")


def read_confidence(path, fmt: str = "auto", scale: Optional[float] = None, invalid=None) -> np.ndarray:
    """A raw confidence/uncertainty map -> float32 (H, W); 0/negatives kept, non-finite -> NaN.

    Integer images (8/16-bit PNG/TIFF): raw / ``scale`` (default 65535 for
    16-bit, 255 for 8-bit). Float maps (PFM, npy, npz, float TIFF): raw /
    ``scale`` (default 1). Raw ``invalid`` -> NaN.
    """
    from ..io.disparity import decode_raw
    from ..io.png import imdecode_unchanged, single_channel

    if fmt not in CONF_FORMATS:
        raise ConfigError(f"unknown confidence format '{fmt}'; known: {', '.join(CONF_FORMATS)}")
    path = Path(path)
    if scale is not None:
        from ..io import positive_scale

        scale = positive_scale(scale)
    suf = path.suffix.lower()
    is_image = fmt == "png" or (fmt in ("auto", "tiff") and suf in _INT_SUFFIXES)
    img = None
    if is_image:
        img = single_channel(path, imdecode_unchanged(path), what="confidence")
        if img.dtype == np.uint16:
            default = 65535.0
        elif img.dtype == np.uint8:
            default = 255.0
        elif fmt == "png":
            raise FormatError(path, f"is a {img.dtype} image, expected 8- or 16-bit integers for fmt='png'")
        else:
            default = 1.0  # a float TIFF
        out = img.astype(np.float64) / (scale or default)
        if invalid is not None:
            out[img == invalid] = np.nan
    else:
        if fmt == "auto" and suf not in (".pfm", ".npy", ".npz"):
            raise FormatError(path, f"cannot tell the confidence format from suffix '{suf}'; "
                                    f"expected .pfm, .png, .npy, .npz, .tif/.tiff or an explicit fmt")
        out = decode_raw(path, "tiff" if fmt == "tiff" else fmt, scale or 1.0, invalid,
                         zero_invalid=False).astype(np.float64)
    out[~np.isfinite(out)] = np.nan
    return out.astype(np.float32)


def _check(root=None, orientation: str = "confidence", fmt: str = "auto") -> None:
    if root is None:
        raise ConfigError("method 'precomputed' needs root= (the folder of confidence maps)")
    if not Path(root).is_dir():
        raise ConfigError(f"precomputed confidence root {root} does not exist or is not a folder")
    if orientation not in ORIENTATIONS:
        raise ConfigError(f"orientation must be one of {ORIENTATIONS}, got {orientation!r}")
    if fmt not in CONF_FORMATS:
        raise ConfigError(f"unknown confidence format '{fmt}'; known: {', '.join(CONF_FORMATS)}")


def locate(inputs, root, fmt: str = "auto", pattern: Optional[str] = None) -> Path:
    """The map file of the frame (a :class:`Frame`, or the frame ``inputs`` describe), InputError
    listing the paths tried."""
    from ..io.layout import FileLayout

    layout_fmt = {"png": "png", "tiff": "tiff", "pfm": "pfm", "npy": "npy", "npz": "npz"}.get(fmt, "auto")
    layout = FileLayout(root, fmt=layout_fmt, pattern=pattern, kind="confidence")
    return layout.find(inputs if isinstance(inputs, Frame) else inputs.as_frame())


def _files(frame: Frame, root=None, fmt: str = "auto", pattern: Optional[str] = None, **_) -> dict:
    return {"confidence": locate(frame, root, fmt, pattern)}


@register_method("precomputed", family="precomputed", needs={"disparity"},
                 description="confidence maps read from files (declared orientation)",
                 provenance="user-supplied files", validate=_check, files=_files)
def precomputed(inputs: Inputs, root=None, fmt: str = "auto", scale: Optional[float] = None,
                pattern: Optional[str] = None, orientation: str = "confidence", log: bool = False,
                invalid=None) -> np.ndarray:
    """Read the frame's confidence map from ``root`` (see the module docstring); float32, higher = more confident."""
    _check(root, orientation, fmt)
    path = locate(inputs, root, fmt, pattern)
    v = read_confidence(path, fmt, scale, invalid)
    if v.shape != inputs.shape:
        raise InputError(f"{path}: confidence map is {v.shape[0]}x{v.shape[1]} but the disparity of frame "
                         f"{inputs.frame_id} (input '{inputs.input_name}') is {inputs.shape[0]}x{inputs.shape[1]}")
    if log:
        with np.errstate(over="ignore"):
            v = np.exp(v.astype(np.float64))
    if orientation == "uncertainty":
        v = -v
    return np.asarray(v, dtype=np.float32)


def make_precomputed_method(name: str, root, *, fmt: str = "auto", scale: Optional[float] = None,
                            pattern: Optional[str] = None, orientation: str = "confidence", log: bool = False,
                            invalid=None, description: str = "", provenance: str = "",
                            register: bool = True) -> ConfidenceMethod:
    """A named precomputed method (e.g. ``"SEDNet-official"``) reading ``root``.

    With ``register`` the name is also registered, so ``get_method(name)``
    and configs can refer to it; registering the same name again with the
    same parameters is a no-op, with other parameters a :class:`ConfigError`.
    """
    _check(root, orientation, fmt)
    params = dict(root=str(root), fmt=fmt, scale=scale, pattern=pattern, orientation=orientation, log=log,
                  invalid=invalid)
    desc = description or f"precomputed {orientation} maps from {root}" + (" (log)" if log else "")
    if register:
        METHODS.load()  # a built-in name must not be taken before its module registers it
        if name in METHODS:
            rec = METHODS.get(name)
            if rec.func is not precomputed or dict(rec.defaults) != params:
                raise ConfigError(f"method name '{name}' is already registered "
                                  f"{'with other parameters' if rec.func is precomputed else 'by another method'}")
        else:
            register_method(name, family="precomputed", needs={"disparity"}, description=desc,
                            provenance=provenance or "user-supplied files", defaults=params,
                            validate=METHODS.get("precomputed").validate, files=_files)(precomputed)
        return get_method(name)
    from dataclasses import replace

    m = get_method("precomputed", **params)
    m.record = replace(m.record, name=name, description=desc, provenance=provenance or m.record.provenance)
    return m
