"""Quality of an input disparity map against ground truth.

Conventions (see :mod:`confbench.frame`): disparities are ``float32`` (H, W)
arrays in **pixels**, ``NaN`` = invalid. ``valid`` is a bool mask of the same
shape (or any shape broadcastable to it) choosing the evaluated pixels; every
valid pixel must have a finite disparity and a finite GT, otherwise an
:class:`~confbench.errors.InputError` is raised (build ``valid`` with
:func:`confbench.metrics.protocol.valid_pixels`).

All rates are **fractions** in [0, 1] (multiply by 100 for %); EPE is in px.
The mean over an empty set is undefined: the functions then return ``NaN``
and :func:`disparity_errors` reports ``n_valid = 0`` so callers can skip.
"""
from __future__ import annotations

from typing import Dict

import numpy as np

from ..errors import InputError

__all__ = ["abs_error", "epe", "bad", "d1", "disparity_errors", "fill_holes_kitti"]

#: D1 (KITTI 2015): an outlier has error > D1_ABS px AND > D1_REL * GT.
D1_ABS = 3.0
D1_REL = 0.05


def abs_error(disp, gt, valid) -> np.ndarray:
    """Per-pixel absolute error ``|disp - gt|`` in px at the valid pixels (1-D float32).

    Raises :class:`InputError` when the shapes differ or a valid pixel has a
    non-finite disparity or GT.
    """
    disp = np.asarray(disp)
    gt = np.asarray(gt)
    if disp.shape != gt.shape:
        raise InputError(f"disparity shape {disp.shape} differs from GT shape {gt.shape}")
    valid = np.broadcast_to(np.asarray(valid, dtype=bool), gt.shape)
    d = disp[valid].astype(np.float32, copy=False)
    g = gt[valid].astype(np.float32, copy=False)
    if not (np.isfinite(d).all() and np.isfinite(g).all()):
        raise InputError("valid pixels must have finite disparity and GT "
                         f"({int((~np.isfinite(d)).sum())} non-finite disparities, "
                         f"{int((~np.isfinite(g)).sum())} non-finite GT values inside the mask)")
    return np.abs(d - g)


def _mean(x: np.ndarray) -> float:
    return float(x.sum(dtype=np.float64) / x.size) if x.size else float("nan")


def epe(disp, gt, valid) -> float:
    """End-point error: mean ``|disp - gt|`` over the valid pixels, in px (NaN if none)."""
    return _mean(abs_error(disp, gt, valid))


def bad(disp, gt, valid, tau: float = 3.0) -> float:
    """Bad-τ rate: fraction of valid pixels with ``|disp - gt| > tau`` px (strict)."""
    return _mean(abs_error(disp, gt, valid) > tau)


def _d1_mask(err: np.ndarray, g: np.ndarray) -> np.ndarray:
    return (err > D1_ABS) & (err > D1_REL * g)


def d1_indicator(err, gt_values) -> np.ndarray:
    """Per-pixel D1 outlier flag (bool) from 1-D errors (px) and the GT (px) at the same pixels."""
    err = np.asarray(err)
    g = np.asarray(gt_values)
    return _d1_mask(err, g)


def d1(disp, gt, valid) -> float:
    """KITTI D1: fraction of valid pixels whose error is > 3 px **and** > 5 % of GT.

    Both conditions are strict (``err > 3`` and ``err > 0.05 * gt``), as in the
    KITTI 2015 devkit. (SEDNet's script divides by ``gt + 1e-6``; the
    difference only matters for errors within 1e-7 px of the 5 % bound.)
    """
    err = abs_error(disp, gt, valid)
    g = np.asarray(gt)[np.broadcast_to(np.asarray(valid, dtype=bool), np.shape(gt))]
    return _mean(_d1_mask(err, g.astype(np.float32, copy=False)))


def disparity_errors(disp, gt, valid) -> Dict[str, float]:
    """All input-quality figures at once.

    Returns ``{"epe": px, "bad1", "bad2", "bad3", "d1": fractions, "n_valid": int}``;
    every value but ``n_valid`` is NaN when no pixel is valid.
    """
    err = abs_error(disp, gt, valid)
    g = np.asarray(gt)[np.broadcast_to(np.asarray(valid, dtype=bool), np.shape(gt))]
    return error_figures(err, g)


def error_figures(err, gt) -> Dict[str, float]:
    """:func:`disparity_errors` from 1-D absolute errors ``err`` (px) and the GT (px) at those pixels."""
    err, g = np.asarray(err), np.asarray(gt)
    return {
        "epe": _mean(err),
        "bad1": _mean(err > 1.0),
        "bad2": _mean(err > 2.0),
        "bad3": _mean(err > 3.0),
        "d1": _mean(_d1_mask(err, g.astype(np.float32, copy=False))),
        "n_valid": int(err.size),
    }


def fill_holes_kitti(disp) -> np.ndarray:
    """Fill invalid pixels along rows like the KITTI devkit (``interpolateBackground``).

    Every run of invalid pixels (NaN / non-finite, or ``<= 0``) inside a row is
    filled with the **smaller** (background) of the two valid disparities
    bounding it; a run touching the left or right image border takes its one
    valid neighbour. Rows without any valid pixel stay NaN (the devkit has
    nothing to extrapolate from either), so callers must still mask them.
    Returns a new ``float32`` (H, W) array in px; valid pixels are unchanged.
    """
    d = np.array(disp, dtype=np.float32, copy=True)
    if d.ndim != 2:
        raise InputError(f"fill_holes_kitti expects an (H, W) disparity, got shape {d.shape}")
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(d) & (d > 0)
    d[~ok] = np.nan
    h, w = d.shape
    if w == 0 or ok.all():
        return d
    cols = np.arange(w)
    # index of the last valid pixel at or left of each column (-1: none)
    left = np.maximum.accumulate(np.where(ok, cols, -1), axis=1)
    # index of the first valid pixel at or right of each column (w: none)
    right = np.minimum.accumulate(np.where(ok, cols, w)[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(h)[:, None]
    lv = np.where(left >= 0, d[rows, np.clip(left, 0, w - 1)], np.nan)
    rv = np.where(right < w, d[rows, np.clip(right, 0, w - 1)], np.nan)
    with np.errstate(invalid="ignore"):
        fill = np.fmin(lv, rv)  # fmin ignores a NaN side (border runs)
    return np.where(ok, d, fill).astype(np.float32, copy=False)
