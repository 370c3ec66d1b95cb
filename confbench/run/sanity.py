"""Sanity checks of input disparities against the GT, before and during a run.

A prediction read with the wrong scale (a x32 PNG read as x256, whole pixels read as x256, a x256
PNG read with scale 1) gives plausible-looking but meaningless numbers. Each input's values are
compared with the GT on the pixels where both are valid: when the median ratio prediction / GT
is outside [1/1.5, 1.5] the run refuses, with one line naming the file, the ratio and the scale
that would fit. ``--no-sanity-check`` (config ``sanity_check = false``, also per input) accepts
the input as it is; every accepted override is recorded in run.json and in the table footers.

Sign: a disparity map has no negative values, and decoding turns negative ones into invalid
pixels. A prediction with negative values on :data:`NEGATIVE_REFUSE` (1 %) or more of its valid
pixels (a sign flipped on part of the frame, an offset or flow map) is refused like a wrong
scale; below that share the run goes on and warns (console, run.json ``warnings``, table
footers) with the share per input. All-negative maps are refused when read (``--negate``).

Size: the first frames' predictions are read before any work, so one at another resolution than
its frame (the common 352x1216 KITTI crop) is refused at once, naming the file and both sizes.

Geometry (:func:`geometry_problem`): the map as read is compared with the GT beside the simple
misreadings of its geometry undone (mirrored left-right, upside down, rotated 180 degrees, a
right-view map given as the left one: warped to the left view through the GT); when one of them
agrees with the GT much better (mean |d - GT| at most :data:`GEOMETRY_MARGIN` times the map's as
read) the run refuses, naming the file, what looks wrong and the fix. Threshold from the shared
KITTI 2015 and MiddEval3 frames with SGBM maps: a correct map's best "undo" is at least 2.2x WORSE
than the map itself; a mirrored / flipped / rotated map's undo is 7x or more better, a right-view
map's 1.5x to 3x better (so 0.7 refuses all of them and keeps a 3x margin for correct maps).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional

import numpy as np

from ..errors import AmbiguousInputError, ConfbenchError, InputError

#: the median ratio prediction / GT must lie in [1 / TOLERANCE, TOLERANCE]
TOLERANCE = 1.5
#: fewer jointly valid pixels than this: no verdict
MIN_PIXELS = 100
#: frames per (dataset, files input) checked before the run starts (every frame is checked again
#: when it is evaluated)
PREFLIGHT_FRAMES = 3
_COMMON_SCALES = (1, 2, 4, 8, 16, 32, 64, 100, 128, 256, 512, 1000, 1024)
#: a prediction with at least this share of negative valid values is refused (see above)
NEGATIVE_REFUSE = 0.01
#: refuse when undoing a geometry misreading brings the mean |d - GT| to this share or less
GEOMETRY_MARGIN = 0.7


def sign_problem(share: float, where: str) -> Optional[str]:
    """The refusal line for a prediction whose valid values are ``share`` negative, else None."""
    if share < NEGATIVE_REFUSE:
        return None
    return (f"{where}: {100 * share:.3g} % of the valid disparities are negative (a sign flipped on part of the "
            f"map, or an offset / flow map?); they would silently count as invalid pixels. Fix the file (or "
            f"--negate when every value is flipped); --no-sanity-check (or sanity_check = false) accepts it, "
            f"counting them invalid")


def sign_warning(share: float) -> Optional[str]:
    """The warning for a small share of negative values (counted invalid), else None."""
    if not 0 < share < NEGATIVE_REFUSE:
        return None
    return f"{100 * share:.2g} % of the valid disparities were negative and count as invalid pixels"


def size_problem(pred_shape, gt_shape, where: str) -> Optional[str]:
    from ..inputs.padding import advice

    if tuple(pred_shape) == tuple(gt_shape):
        return None
    (h, w), (gh, gw) = pred_shape, gt_shape
    hint = (" (a crop, e.g. KITTI's 352x1216: pad it back to the frame's size, as the KITTI devkit does "
            "with zeros = invalid)" if h <= gh and w <= gw else "")
    pad = advice(pred_shape, gt_shape)
    return (f"{where}: prediction is {h}x{w} but the frame (its GT) is {gh}x{gw}{hint}; predictions must be at "
            f"the frame's resolution" + (pad or " (--skip-missing skips such frames)"))


def median_ratio(pred: np.ndarray, gt: np.ndarray) -> Optional[tuple]:
    """(median of pred / GT, number of pixels) over pixels where both are finite and > 0, or None
    (also when the shapes differ: that error is reported, with the file, where the map is read)."""
    if np.shape(pred) != np.shape(gt):
        return None
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = np.isfinite(pred) & np.isfinite(gt) & (pred > 0) & (gt > 0)
    n = int(ok.sum())
    if n < MIN_PIXELS:
        return None
    return float(np.median(pred[ok].astype(np.float64) / gt[ok].astype(np.float64))), n


def scale_problem(pred: np.ndarray, gt: np.ndarray, *, what: str, fmt: str = "auto", scale: float = 1.0,
                  path: Optional[Path] = None) -> Optional[str]:
    """None when ``pred`` agrees with ``gt`` in scale, else one line saying what looks wrong and
    what would fit. ``fmt`` / ``scale``: how the file was decoded (a KITTI PNG is value / 256)."""
    r = median_ratio(pred, gt)
    if r is None:
        return None
    ratio, n = r
    if 1 / TOLERANCE <= ratio <= TOLERANCE:
        return None
    looks = (f"values look {ratio:.3g}x too large" if ratio > 1 else f"values look {1 / ratio:.3g}x too small")
    where = f"{path}" if path is not None else what
    png = fmt in ("png", "kitti") or (fmt == "auto" and path is not None and Path(path).suffix.lower() == ".png")
    if png:
        current = 256.0 if fmt in ("kitti", "auto") else float(scale)
        fit = current * ratio
        snap = min(_COMMON_SCALES, key=lambda s: abs(np.log(fit / s)))
        if abs(np.log(fit / snap)) < np.log(1.15):
            hint = f"is this a x{snap:g} PNG? use scale={snap:g} (with fmt=png; on --pred NAME=DIR:fmt=png:scale={snap:g})"
        else:
            hint = f"a scale of about {fit:.4g} would fit (fmt=png, scale=...)"
    else:
        hint = ("is the map at another resolution, in another unit, or not a disparity (depth?)"
                if ratio > 1 else "is the map at a lower resolution (rescale it to the frame's pixels)?")
    med_p = f"{ratio:.3g} x GT"
    return (f"{where}: {looks} compared with the GT ({med_p}, median over {n} pixels); {hint}; "
            f"--no-sanity-check (or sanity_check = false) accepts it as it is")


def _mean_error(d: np.ndarray, gt: np.ndarray) -> Optional[float]:
    ok = np.isfinite(d) & np.isfinite(gt) & (gt > 0)
    return float(np.abs(d[ok] - gt[ok]).mean()) if int(ok.sum()) >= MIN_PIXELS else None


def _right_as_left(d: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """A right-view disparity map seen from the left view: left (y, x) <- right (y, x - GT(y, x))."""
    h, w = gt.shape
    y, x = np.mgrid[0:h, 0:w]
    xr = np.round(x - np.nan_to_num(gt, nan=0.0)).astype(np.int64)
    ok = (xr >= 0) & (xr < w) & np.isfinite(gt)
    out = np.full(gt.shape, np.nan, np.float32)
    out[ok] = d[y[ok], xr[ok]]
    return out


#: what looks wrong -> (how to undo it, the fix to name)
_MISREADINGS = {
    "mirrored left-right": (lambda d, g: d[:, ::-1], "the map is stored mirrored: flip it back (np.fliplr)"),
    "upside down": (lambda d, g: d[::-1], "the map is stored upside down: flip it back (np.flipud)"),
    "rotated 180 degrees": (lambda d, g: d[::-1, ::-1], "the map is stored rotated: rotate it back (np.rot90(d, 2))"),
    "the RIGHT view's disparity": (_right_as_left, "give the left view's map as the prediction (the right one "
                                                   "goes to --pred-right)"),
}


def geometry_problem(pred: np.ndarray, gt: np.ndarray, where: str) -> Optional[str]:
    """None when ``pred`` agrees with ``gt`` at least as well as under any undone misreading of its
    geometry (see the module docstring), else one line saying what looks wrong and the fix."""
    if np.shape(pred) != np.shape(gt):
        return None
    e0 = _mean_error(pred, gt)
    if e0 is None or e0 == 0:
        return None
    scores = {}
    for what, (undo, fix) in _MISREADINGS.items():
        e = _mean_error(undo(pred, gt), gt)
        if e is not None:
            scores[what] = (e, fix)
    if not scores:
        return None
    what, (e, fix) = min(scores.items(), key=lambda kv: kv[1][0])
    if e > GEOMETRY_MARGIN * e0:
        return None
    return (f"{where}: the map looks {what}: mean |d - GT| is {e0:.3g} px as read but {e:.3g} px with that undone; "
            f"{fix}; --no-sanity-check (or sanity_check = false) accepts it as it is")


@dataclass
class Checks:
    missing: List[str] = field(default_factory=list)
    enabled: Dict[str, bool] = field(default_factory=dict)
    notes: List[str] = field(default_factory=list)
    overrides: List[str] = field(default_factory=list)
    #: (dataset key, input name) -> spec keys the checks settled (``crop=auto`` -> the convention)
    resolved: Dict[tuple, dict] = field(default_factory=dict)


def preflight_inputs(cfg, frames: Dict[str, list], inputs_of: Callable) -> Checks:
    """Before any work: every ``files`` input's file for every frame (missing ones listed,
    ambiguous ones refused at once) and the scale of the first :data:`PREFLIGHT_FRAMES` frames
    of each (dataset, files input)."""
    from .sources import get_source

    out = Checks()
    for spec in cfg.inputs:
        on = bool(cfg.sanity_check) and bool(spec.get("sanity_check", True))
        out.enabled[spec["name"]] = on
        if not on:
            how = "--no-sanity-check" if not cfg.sanity_check else "sanity_check = false on the input"
            out.overrides.append(f"input '{spec['name']}': scale sanity check against the GT disabled ({how})")
    for d in cfg.datasets:
        for spec in inputs_of(cfg, d):
            if spec.get("type") != "files":
                continue
            src = get_source(spec)
            checked = 0
            for fr in frames[d.key]:
                try:
                    path = src.layout.find(fr)
                except AmbiguousInputError:
                    raise  # ambiguous: never pick one
                except InputError:
                    out.missing.append(f"input '{spec['name']}' has no file for {d.key}/{fr.frame_id} under "
                                       f"{src.layout.root}")
                    continue
                if checked >= PREFLIGHT_FRAMES or fr.gt is None:
                    continue
                out.notes += sorted(n for n in src.layout.notes if n not in out.notes)
                checked += 1
                try:
                    (pred, seen), gt = src.layout.read_checked(path), fr.load_gt()
                    if not np.isfinite(pred).any():
                        raise InputError(f"{path}: no valid pixel (all NaN, non-finite or <= 0 after decoding with "
                                         f"fmt={src.layout.fmt}, scale={src.layout.scale}, invalid={src.layout.invalid}"
                                         f"); check the file and its options (docs/data.md)")
                except ConfbenchError as exc:
                    if cfg.skip_missing or d.skip_missing:
                        continue  # --skip-missing: the frame is skipped, with this reason, when evaluated
                    raise InputError(f"input '{spec['name']}': {exc} (before any work; --skip-missing evaluates "
                                     f"the frames that can be read)") from None
                pred = _uncropped(src, pred, gt, fr, spec, d.key, path, out)
                problem = size_problem(pred.shape, gt.shape, str(path))
                if problem and not (cfg.skip_missing or d.skip_missing):
                    raise InputError(f"input '{spec['name']}': {problem}")
                if problem:
                    continue  # --skip-missing: the frame is skipped, with this reason, when evaluated
                # geometry before scale: a flipped map also has a wrong median ratio, for another reason
                msg = sign_problem(seen.get("negative_share", 0.0), str(path)) or \
                    geometry_problem(pred, gt, str(path)) or \
                    scale_problem(pred, gt, what=f"input '{spec['name']}'", fmt=src.layout.fmt,
                                  scale=src.layout.scale, path=path)
                if msg is None:
                    continue
                if out.enabled[spec["name"]]:
                    raise InputError(f"input '{spec['name']}': {msg}")
                out.overrides.append(f"input '{spec['name']}' accepted although {msg.split(': ', 1)[1].split(';')[0]} "
                                     f"({d.key}/{fr.frame_id})")
    return out


def _uncropped(src, pred, gt, frame, spec, ds_key, path, out: Checks):
    """The preflight's map with the input's padding removed; ``crop=auto`` is settled here, on the
    first checked frame, once for the (dataset, input), and said (run.json notes)."""
    from ..inputs.padding import choose, padded, unpad

    crop = out.resolved.get((ds_key, spec["name"]), {}).get("crop", spec.get("crop", "none"))
    if crop == "none" or tuple(pred.shape) == tuple(gt.shape) or padded(pred.shape, gt.shape) is None:
        return pred
    if crop == "auto":
        crop, why = choose(pred, gt, f"input '{spec['name']}': {path}")
        out.resolved[(ds_key, spec["name"])] = {"crop": crop}
        out.notes.append(f"input '{spec['name']}' on {ds_key}: {why}")
    return unpad(pred, gt.shape, crop, str(path))


def preflight_prior(prior, frames: Dict[str, list], methods: List[str]) -> None:
    """Before any work: a prior read from files must decode for the first frame of every dataset
    when methods asked for by name need it (else they could not run on any frame)."""
    from ..errors import ConfigError

    for ds, frs in frames.items():
        fr = frs[0]
        try:
            prior.compute(fr, None, fr.load_gt() if fr.gt is not None else None)
        except ConfbenchError as exc:
            raise ConfigError(f"{', '.join(methods)} need the relative-depth prior, but it cannot be read for "
                              f"{ds}/{fr.frame_id}: {exc}") from None
