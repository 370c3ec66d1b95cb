"""The evaluation protocol: every convention a number depends on, in one record.

A :class:`Protocol` is frozen and serialisable (``to_dict`` / ``from_dict``);
``describe()`` gives the one-paragraph text written into run.json and table
footers. Named presets (:data:`PRESETS`):

* ``"default"``: confbench's own, the paper's figure: density-EPE AUC × 100,
  pooled over all pixels of a dataset, 20 steps, expected curve under random
  tie breaking, all GT pixels, holes intersected (coverage reported);
* ``"sednet"``: lly00412/SEDNet ``generate_statistic.py``: pooled,
  0 < GT < 192, sorted prefixes (its unstable argsort, made deterministic
  as a stable sort), its ``linspace`` prefix truncation, × 100, plus the D1
  curve and the closed-form optimal D1-AUC;
* ``"poggi"``: mattpoggi/self-adapting-confidence ``AUC.py``: per image,
  bad-3, percentile thresholds (``conf >= percentile``), mean of per-image
  AUCs as a fraction.

:func:`valid_pixels` / :func:`select_pixels` apply the pixel rules.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Dict, Mapping, NamedTuple, Optional, Union

import numpy as np

from ..errors import ConfigError, InputError, MissingInputError, UnknownNameError
from .disparity import fill_holes_kitti
from .roc import PREFIXES, TIES

__all__ = ["Protocol", "PRESETS", "get_protocol", "valid_pixels", "select_pixels",
           "Selection", "prepare_confidence"]

_CHOICES = {
    "metric": ("epe", "bad"),
    "pooling": ("pooled", "per-image"),
    "ties": TIES,
    "thresholds": ("prefix", "percentile"),
    "prefix": PREFIXES,
    "holes": ("intersect", "fill"),
    "nan_confidence": ("lowest",),
}


@dataclass(frozen=True)
class Protocol:
    """How confidence curves are computed and aggregated.

    Units: ``tau``, ``min_disp``, ``max_disp`` in px of the frame's
    resolution; AUCs are multiplied by ``scale`` (100 → "AUC × 100");
    curves stay in metric units (px for "epe", fraction for "bad").

    Fields:
      name: label recorded with results.
      metric: "epe" (mean absolute error, px) or "bad" (rate of error > tau).
      tau: bad-τ threshold in px (used when metric == "bad").
      pooling: "pooled" (one curve over all pixels of all frames; frames in
        the order added, i.e. sorted frame id) or "per-image" (mean of the
        per-frame AUCs and curves).
      density_steps: densities 0, 1/steps, ..., 1.
      ties: "exact" (expected curve under random tie breaking) or "sort"
        (stable descending sort: ties in pixel order, frames in order).
      thresholds: "prefix" (top-k pixels at each density) or "percentile"
        (AUC.py: subsets conf >= percentile; per-image only).
      prefix: prefix length rule, "trunc" floor(δN), "sednet" int(linspace),
        or "exact" fractional δN (see :mod:`confbench.metrics.roc`).
      min_disp: GT must be > min_disp.  max_disp: GT must be < max_disp (None: no bound).
      mask: "all" (every valid GT pixel) or a mask name such as "noc".
      scale: multiplier of AUCs (100.0 or 1.0).
      holes: "intersect" (pixels where GT and input are both valid; coverage
        reported) or "fill" (input holes filled with fill_holes_kitti, every
        GT pixel evaluated; rows with no valid input still excluded).
      nan_confidence: "lowest": NaN confidence counts as -inf (retained last).
      d1_auc: also compute the density-D1 curve, its AUC and the closed-form
        optimal D1-AUC (SEDNet's extra figure).
    """

    name: str = "default"
    metric: str = "epe"
    tau: float = 3.0
    pooling: str = "pooled"
    density_steps: int = 20
    ties: str = "exact"
    thresholds: str = "prefix"
    prefix: str = "trunc"
    min_disp: float = 0.0
    max_disp: Optional[float] = None
    mask: str = "all"
    scale: float = 100.0
    holes: str = "intersect"
    nan_confidence: str = "lowest"
    d1_auc: bool = False

    def __post_init__(self):
        for f, allowed in _CHOICES.items():
            v = getattr(self, f)
            if v not in allowed:
                raise ConfigError(f"protocol '{self.name}': {f} = {v!r} is not one of "
                                  f"{', '.join(map(repr, allowed))}")
        if not isinstance(self.density_steps, (int, np.integer)) or self.density_steps < 1:
            raise ConfigError(f"protocol '{self.name}': density_steps must be a positive integer, "
                              f"got {self.density_steps!r}")
        if not (np.isfinite(self.tau) and self.tau >= 0):
            raise ConfigError(f"protocol '{self.name}': tau must be a finite px value >= 0")
        if self.max_disp is not None and not self.max_disp > self.min_disp:
            raise ConfigError(f"protocol '{self.name}': max_disp ({self.max_disp}) must exceed "
                              f"min_disp ({self.min_disp})")
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise ConfigError(f"protocol '{self.name}': scale must be a positive number")
        if not isinstance(self.mask, str) or not self.mask:
            raise ConfigError(f"protocol '{self.name}': mask must be a mask name such as 'all' or 'noc'")
        if self.thresholds == "percentile" and self.pooling != "per-image":
            raise ConfigError(f"protocol '{self.name}': percentile thresholds are defined per image "
                              "(AUC.py); use pooling='per-image' or thresholds='prefix'")
        if self.thresholds == "percentile" and self.prefix == "exact":
            raise ConfigError(f"protocol '{self.name}': prefix='exact' applies to prefix thresholds only")

    # -- serialisation ---------------------------------------------------
    def to_dict(self) -> Dict[str, object]:
        """Plain JSON-able dict of every field."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, object]) -> "Protocol":
        """Inverse of :meth:`to_dict`; unknown keys raise :class:`ConfigError`."""
        known = {f.name for f in fields(cls)}
        extra = sorted(set(d) - known)
        if extra:
            raise ConfigError(f"unknown protocol field(s) {', '.join(extra)} "
                              f"(known: {', '.join(sorted(known))})")
        kw = dict(d)
        if "density_steps" in kw and isinstance(kw["density_steps"], float) and kw["density_steps"].is_integer():
            kw["density_steps"] = int(kw["density_steps"])
        return cls(**kw)

    # -- text --------------------------------------------------------------
    def describe(self) -> str:
        """One paragraph stating every convention (for run.json and table footers)."""
        if self.metric == "epe":
            what = "density-EPE curves (mean absolute disparity error of the retained pixels, px)"
        else:
            what = f"density-bad-{self.tau:g} curves (share of retained pixels with error > {self.tau:g} px)"
        rng = f"GT > {self.min_disp:g} px" + ("" if self.max_disp is None else f" and GT < {self.max_disp:g} px")
        mask = "every valid GT pixel" if self.mask == "all" else f"pixels of the '{self.mask}' mask"
        if self.holes == "intersect":
            holes = ("only where the input disparity is valid too (coverage = share of those GT pixels "
                     "the input covers is reported)")
        else:
            holes = ("with input holes filled first along rows from the background side (KITTI devkit "
                     "style; rows without any valid input pixel stay excluded)")
        if self.thresholds == "percentile":
            order = (f"subsets keep the pixels with confidence >= its q-th percentile, q = "
                     f"{100 / self.density_steps:g}, ..., {100 - 100 / self.density_steps:g} (tied pixels "
                     "enter together), plus the full set and 0 at density 0; area by the trapezoid rule "
                     f"with dx = 1/{self.density_steps} in AUC.py's point order")
        else:
            plen = {"trunc": "floor(density x N) pixels",
                    "sednet": "int(linspace(0, N, steps + 1)) pixels (SEDNet's arithmetic)",
                    "exact": "the fractional length density x N (linear inside the next pixel)"}[self.prefix]
            tie = ("ties broken as the expected value under uniformly random tie breaking (exact)"
                   if self.ties == "exact" else
                   "ties kept in pixel order (stable sort; frames in sorted frame-id order)")
            order = (f"pixels retained in descending confidence, prefix of {plen} at densities 0, "
                     f"1/{self.density_steps}, ..., 1, value 0 at density 0; {tie}; area by the "
                     "trapezoid rule")
        pool = ("pooled over all pixels of all frames of a dataset" if self.pooling == "pooled"
                else "computed per image and averaged over images")
        opt = ("optimal curve: the same with pixels in ascending true error" if self.thresholds == "prefix"
               else "optimal: the same with -|error| as the confidence")
        extra = (" The density-D1 curve (error > 3 px and > 5 % of GT) is also computed, with the "
                 "optimal D1-AUC from the closed form eps + (1 - eps) ln(1 - eps)." if self.d1_auc else "")
        scale = "x 100" if self.scale == 100 else ("as a fraction" if self.scale == 1 else f"x {self.scale:g}")
        return (f"Protocol '{self.name}': {what}, {pool}; evaluated pixels: {mask} with {rng}, {holes}. "
                f"Order: {order}; {opt}. AUC reported {scale} (curves unscaled); NaN confidences count "
                f"as the lowest; frames with no evaluated pixel are skipped and counted.{extra}")


PRESETS: Dict[str, Protocol] = {
    "default": Protocol(name="default"),
    "sednet": Protocol(name="sednet", metric="epe", pooling="pooled", ties="sort", prefix="sednet",
                       min_disp=0.0, max_disp=192.0, scale=100.0, d1_auc=True),
    "poggi": Protocol(name="poggi", metric="bad", tau=3.0, pooling="per-image", thresholds="percentile",
                      scale=1.0),
}


def get_protocol(name_or_dict: Union[str, Mapping, Protocol, None] = "default", **overrides) -> Protocol:
    """A preset by name, a dict (fields; ``"base"`` may name a preset to start from) or a Protocol,
    with ``overrides`` applied. Unknown names raise :class:`UnknownNameError`, bad fields
    :class:`ConfigError`."""
    if name_or_dict is None:
        name_or_dict = "default"
    if isinstance(name_or_dict, Protocol):
        base = name_or_dict
    elif isinstance(name_or_dict, str):
        if name_or_dict not in PRESETS:
            raise UnknownNameError("protocol", name_or_dict, PRESETS)
        base = PRESETS[name_or_dict]
    elif isinstance(name_or_dict, Mapping):
        d = dict(name_or_dict)
        b = d.pop("base", None)
        if b is None:
            base = Protocol.from_dict(d)
        else:
            base = get_protocol(b, **d)
    else:
        raise ConfigError(f"a protocol is a preset name, a dict or a Protocol, not {type(name_or_dict).__name__}")
    if not overrides:
        return base
    known = {f.name for f in fields(Protocol)}
    extra = sorted(set(overrides) - known)
    if extra:
        raise ConfigError(f"unknown protocol field(s) {', '.join(extra)} (known: {', '.join(sorted(known))})")
    return replace(base, **overrides)


# ---------------------------------------------------------------------------
# pixel selection
# ---------------------------------------------------------------------------

def _gt_rule(gt: np.ndarray, masks: Optional[Mapping[str, np.ndarray]], protocol: Protocol) -> np.ndarray:
    gt = np.asarray(gt)
    with np.errstate(invalid="ignore"):
        m = np.isfinite(gt) & (gt > protocol.min_disp)
        if protocol.max_disp is not None:
            m &= gt < protocol.max_disp
    if protocol.mask != "all":
        masks = masks or {}
        if protocol.mask not in masks:
            raise MissingInputError(f"protocol '{protocol.name}'", f"mask '{protocol.mask}'",
                                    f"the frame has masks {sorted(masks) or 'none'}")
        mk = np.asarray(masks[protocol.mask], dtype=bool)
        if mk.shape != gt.shape:
            raise InputError(f"mask '{protocol.mask}' has shape {mk.shape}, GT has {gt.shape}")
        m &= mk
    return m


def valid_pixels(gt, masks, disp, protocol: Protocol) -> np.ndarray:
    """Bool (H, W) mask of the evaluated pixels.

    GT finite and ``min_disp < GT`` (``< max_disp`` when set), inside the
    protocol's mask (``"all"`` needs none; another name must be in ``masks``,
    else :class:`MissingInputError`), and: holes "intersect" → the input
    disparity is finite too; "fill" → the disparity after
    :func:`fill_holes_kitti` is finite (pass the raw disparity; filling is
    idempotent, so an already filled one gives the same mask; use
    :func:`select_pixels` to get the filled errors). ``disp=None`` applies
    the GT rules only (the pixels counted for coverage).
    """
    gt = np.asarray(gt)
    m = _gt_rule(gt, masks, protocol)
    if disp is None:
        return m
    disp = np.asarray(disp)
    if disp.shape != gt.shape:
        raise InputError(f"disparity shape {disp.shape} differs from GT shape {gt.shape}")
    d = fill_holes_kitti(disp) if protocol.holes == "fill" else disp
    return m & np.isfinite(d)


def prepare_confidence(conf, protocol: Protocol) -> np.ndarray:
    """float32 confidence with the protocol's NaN rule applied (NaN → -inf for "lowest")."""
    c = np.array(conf, dtype=np.float32, copy=True)
    c[np.isnan(c)] = -np.inf
    return c


class Selection(NamedTuple):
    """The evaluated pixels of one frame, as 1-D arrays in row-major pixel order.

    ``err``: |disp − GT| in px (float32, disparity filled when holes == "fill");
    ``conf``: float32 (NaN → −inf) or None; ``gt``: GT in px at those pixels;
    ``valid``: the (H, W) mask; ``n_gt``: pixels passing the GT rules;
    ``coverage``: share of those the raw input disparity covers (1.0 if n_gt == 0).
    """

    err: np.ndarray
    conf: Optional[np.ndarray]
    gt: np.ndarray
    valid: np.ndarray
    n_gt: int
    coverage: float


def select_pixels(gt, masks, disp, conf, protocol: Protocol) -> Selection:
    """Apply the protocol's pixel rules to one frame (what the runner calls per frame).

    ``conf`` may be None (optimal only). All maps are (H, W) at the frame's resolution.
    """
    gt = np.asarray(gt, dtype=np.float32)
    disp = np.asarray(disp, dtype=np.float32)
    if disp.shape != gt.shape:
        raise InputError(f"disparity shape {disp.shape} differs from GT shape {gt.shape}")
    if conf is not None and np.shape(conf) != gt.shape:
        raise InputError(f"confidence shape {np.shape(conf)} differs from GT shape {gt.shape}")
    g = _gt_rule(gt, masks, protocol)
    n_gt = int(g.sum())
    coverage = float((g & np.isfinite(disp)).sum() / n_gt) if n_gt else 1.0
    d = fill_holes_kitti(disp) if protocol.holes == "fill" else disp
    valid = g & np.isfinite(d)
    err = np.abs(d[valid] - gt[valid]).astype(np.float32, copy=False)
    c = None if conf is None else prepare_confidence(np.asarray(conf)[valid], protocol)
    return Selection(err, c, gt[valid], valid, n_gt, coverage)
