"""Undo the padding stereo networks add to their inputs (and so to the disparity they write).

A prediction larger than its frame in both dimensions, by less than :data:`MAX_PAD` pixels each, was
padded. Where the extra rows and columns went depends on the code that wrote it (``crop=`` on a
``files`` input, ``--pred NAME=DIR:crop=...``):

* ``top-right``: all extra rows on top, all extra columns on the right (PSMNet / GwcNet KITTI test
  code, ``F.pad(img, (0, right, top, 0))``: 375x1242 -> 384x1248);
* ``split``: rows split top / bottom, columns left / right, ``pad // 2`` first (RAFT / IGEV
  ``InputPadder(mode="sintel")``);
* ``split-bottom``: rows all at the bottom, columns split left / right (``InputPadder`` in any
  other mode, e.g. ``"kitti"``);
* ``bottom-right``: rows at the bottom, columns on the right (``np.pad(d, [(0, ph), (0, pw)])``).

``auto`` compares the map cropped under each convention with the GT and takes the one under which
it agrees far better (:func:`choose`: mean absolute error at most :data:`AUTO_MARGIN` times that of
any other distinct crop); it refuses when none agrees (the map is not just padded) or several do.
"""
from __future__ import annotations

from typing import Dict, Optional, Tuple

import numpy as np

from ..errors import ConfigError, InputError

#: padding no network adds more of (a multiple of 64 at most) -- larger differences are no padding
MAX_PAD = 64
#: the conventions, in the order ``auto`` lists them
CONVENTIONS = ("top-right", "split", "split-bottom", "bottom-right")
CHOICES = ("none", "auto") + CONVENTIONS
#: ``auto``: the best crop's mean |d - GT| must be at most this share of every other crop's
AUTO_MARGIN = 0.5
#: ``auto``: ... and at most this (px): a map no crop brings near the GT is not just padded
AUTO_MAX_ERROR = 10.0


def check_choice(crop: str, where: str) -> str:
    if crop not in CHOICES:
        raise ConfigError(f"{where}: crop={crop!r} is not one of {', '.join(CHOICES)}")
    return crop


def padded(pred_shape, shape) -> Optional[Tuple[int, int]]:
    """(extra rows, extra columns) when ``pred_shape`` can be ``shape`` padded, else None."""
    ph, pw = int(pred_shape[0]) - int(shape[0]), int(pred_shape[1]) - int(shape[1])
    if ph < 0 or pw < 0 or (ph == 0 and pw == 0) or ph >= MAX_PAD or pw >= MAX_PAD:
        return None
    return ph, pw


def offsets(convention: str, ph: int, pw: int) -> Tuple[int, int]:
    """(first row, first column) of the frame inside a map padded by (ph, pw) under ``convention``."""
    return {"top-right": (ph, 0), "split": (ph // 2, pw // 2), "split-bottom": (0, pw // 2),
            "bottom-right": (0, 0)}[convention]


def unpad(d: np.ndarray, shape, convention: str, where: str = "prediction") -> np.ndarray:
    """``d`` cropped back to ``shape`` under ``convention``; a map of the frame's size is returned
    as it is; one that cannot be ``shape`` padded raises InputError."""
    if tuple(d.shape[:2]) == tuple(shape[:2]):
        return d
    pad = padded(d.shape, shape)
    if pad is None:
        raise InputError(f"{where}: is {d.shape[0]}x{d.shape[1]}, which is not the frame's {shape[0]}x{shape[1]} "
                         f"padded (crop={convention} needs a map larger by less than {MAX_PAD} px in both directions)")
    r, c = offsets(convention, *pad)
    return np.ascontiguousarray(d[r:r + int(shape[0]), c:c + int(shape[1])])


def crop_errors(d: np.ndarray, gt: np.ndarray) -> Dict[str, float]:
    """Mean |crop - GT| (px) on the pixels valid in both, per convention (NaN: no common pixel)."""
    out = {}
    for conv in CONVENTIONS:
        c = unpad(d, gt.shape, conv)
        ok = np.isfinite(c) & np.isfinite(gt) & (gt > 0)
        out[conv] = float(np.abs(c[ok] - gt[ok]).mean()) if ok.any() else float("nan")
    return out


def choose(d: np.ndarray, gt: np.ndarray, where: str) -> Tuple[str, str]:
    """``crop=auto``: (the convention, a sentence saying why) or InputError when none or several fit.
    Conventions giving the same crop (e.g. no extra rows) count once."""
    pad = padded(d.shape, gt.shape)
    if pad is None:
        raise InputError(f"{where}: crop=auto: the map is {d.shape[0]}x{d.shape[1]}, not the frame's "
                         f"{gt.shape[0]}x{gt.shape[1]} padded")
    errs = crop_errors(d, gt)
    distinct: Dict[Tuple[int, int], str] = {}
    for conv in CONVENTIONS:
        distinct.setdefault(offsets(conv, *pad), conv)
    ranked = sorted(((errs[c], c) for c in distinct.values() if np.isfinite(errs[c])))
    text = ", ".join(f"{c} {e:.3g} px" for e, c in ranked)
    if not ranked or ranked[0][0] > AUTO_MAX_ERROR:
        raise InputError(f"{where}: crop=auto: no padding convention brings the map near the GT (mean |d - GT|: "
                         f"{text or 'no common pixel'}); is it a disparity of this frame?")
    best_err, best = ranked[0]
    if len(ranked) > 1 and not best_err < AUTO_MARGIN * ranked[1][0]:
        raise InputError(f"{where}: crop=auto cannot tell the padding apart (mean |d - GT|: {text}); name it: "
                         f"crop={' or crop='.join(c for _, c in ranked[:2])}")
    return best, (f"crop=auto chose '{best}' ({pad[0]} extra rows, {pad[1]} extra columns; mean |d - GT| {text})")


def advice(pred_shape, shape) -> str:
    """The fix to name when a size mismatch is padding ('' when it is not)."""
    pad = padded(pred_shape, shape)
    if pad is None:
        return ""
    return (f"; it looks padded ({pad[0]} extra rows, {pad[1]} extra columns, as networks pad their input): "
            f"add :crop=auto to --pred (or crop=top-right | split | split-bottom | bottom-right; "
            f"crop = \"auto\" on a config's input)")
