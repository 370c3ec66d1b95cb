"""The evaluation protocol: every convention a number depends on, in one record.

A :class:`Protocol` is frozen and serialisable (``to_dict`` / ``from_dict``);
``describe()`` gives the one-paragraph text written into run.json and table
footers. Named presets (:data:`PRESETS`):

* ``"default"``: confbench's own, the paper's figure: density-EPE AUC × 100,
  pooled over all pixels of a dataset, 20 steps, expected curve under random
  tie breaking, all GT pixels, holes intersected (coverage reported);
* ``"sednet"``: lly00412/SEDNet ``generate_statistic.py`` as shipped: pooled,
  0 < GT < 192, input holes read as 0 px (the script reads the maps it is
  given), sorted prefixes with its ``linspace`` prefix truncation, × 100,
  plus the D1 curve and the closed-form optimal D1-AUC. The script sorts
  with numpy's default (unstable) argsort, so on tied confidences its number
  depends on the numpy version; the preset does the same
  (``ties="numpy-argsort"``: the script's own order for the installed
  numpy); ``ties="exact"`` gives the expected value over tie orders (what an
  order-free script would give) and ``holes="intersect"`` confbench's rule;
* ``"poggi"``: mattpoggi/self-adapting-confidence ``AUC.py`` as shipped: per
  image, bad-3, GT > 0, input holes read as 0 px (its PNGs), percentile
  thresholds (``conf >= percentile``), mean of per-image AUCs as a fraction;
* ``"laf"``: LAF-Net's ``evaluate.py`` (Kim et al., CVPR 2019; copied into
  SEDNet's and DPS-Confidence's repositories): per image, bad-3 (``>``),
  GT > 0, no max-disparity cut, input holes read as 0 px, thresholds
  ``np.percentile(-conf, q)`` for q = 5, ..., 100 keeping ``-conf <= t``;
  20 points at densities 0.05 ... 1 (no density-0 point), trapezoid with
  dx = 0.05 over [0.05, 1], × 100; per-image closed-form optimum
  ε + (1 − ε) ln(1 − ε). (AUC_laf = AUC_poggi − 0.025 · curve(5 %) on the
  same pixels and scale.)

Error criteria (:func:`criteria`): the primary one (``metric``/``tau``) gives
the columns ``auc``, ``opt_auc``, ``ratio`` and the curves ``curve`` /
``opt_curve``; each entry of ``extra_metrics`` (``"epe"``, ``"bad<τ>"`` such
as ``"bad3"`` / ``"bad0.5"``, ``"d1"``) adds ``auc_<name>``,
``opt_auc_<name>``, ``ratio_<name>`` and the curves ``<name>_curve`` /
``<name>_opt_curve`` (``--metric epe,bad3,d1`` = primary "epe" + extras
"bad3", "d1"; see :func:`parse_metrics`).

:func:`valid_pixels` / :func:`select_pixels` apply the pixel rules.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Dict, Mapping, NamedTuple, Optional, Tuple, Union

import numpy as np

from ..errors import ConfigError, InputError, MissingInputError, UnknownNameError
from .criteria import criteria
from .disparity import fill_holes_kitti
from .roc import PREFIXES, TIES

__all__ = ["Protocol", "PRESETS", "get_protocol", "valid_pixels", "select_pixels",
           "Selection", "prepare_confidence"]

_CHOICES = {
    "metric": ("epe", "bad", "d1"),
    "pooling": ("pooled", "per-image"),
    "ties": TIES,
    "thresholds": ("prefix", "percentile", "neg-percentile"),
    "prefix": PREFIXES,
    "holes": ("intersect", "fill", "zero"),
    "density_zero": ("keep", "omit"),
    "optimum": ("sorted", "closed-form"),
}

#: run.json fields of older confbench versions that carried one legal value only (dropped on read)
_LEGACY_FIELDS = {"nan_confidence": "lowest"}


@dataclass(frozen=True)
class Protocol:
    """How confidence curves are computed and aggregated.

    Units: ``tau``, ``min_disp``, ``max_disp`` in px of the frame's
    resolution; AUCs are multiplied by ``scale`` (100 → "AUC × 100");
    curves stay in metric units (px for "epe", fraction for "bad").

    Fields:
      name: label recorded with results.
      metric: the primary error criterion: "epe" (mean absolute error, px),
        "bad" (rate of error > tau) or "d1" (KITTI D1: error > 3 px and > 5 %
        of GT; needs the GT values).
      tau: bad-τ threshold in px (used when metric == "bad").
      extra_metrics: further criteria computed on the same order, as names
        "epe", "bad<τ>" (e.g. "bad3", "bad0.5") or "d1"; each adds the
        columns auc_<name>, opt_auc_<name>, ratio_<name> and the curves
        <name>_curve, <name>_opt_curve.
      pooling: "pooled" (one curve over all pixels of all frames; frames in
        the order added, i.e. sorted frame id) or "per-image" (mean of the
        per-frame AUCs and curves).
      density_steps: densities 0, 1/steps, ..., 1.
      ties: "exact" (expected curve under random tie breaking), "sort"
        (stable descending sort: ties in pixel order, frames in order) or
        "numpy-argsort" (SEDNet's ``np.argsort(-conf)`` on the float32
        confidences in pixel-concatenation order, numpy's default kind: the
        script's own order, bit for bit for the installed numpy; pooled runs
        then hold every pixel's confidence in memory at once).
      thresholds: "prefix" (top-k pixels at each density), "percentile"
        (AUC.py: subsets conf >= np.percentile(conf, q), q = 100/steps ...
        100 - 100/steps, plus the full set) or "neg-percentile" (LAF's
        evaluate.py: subsets -conf <= np.percentile(-conf, q), q = 100/steps
        ... 100); percentile rules are per-image only. Non-finite
        confidences (already -inf) rank lowest without NaN thresholds: they
        take a value just below the smallest finite one before percentiles
        are taken.
      density_zero: "keep" (the curve's value 0 at density 0 is part of the
        area) or "omit" (LAF: the area covers [1/steps, 1] only; curves still
        store 0 at density 0).
      optimum: "sorted" (the same curve with pixels in ascending true error)
        or "closed-form" (bad-τ / D1 only: ε + (1 − ε) ln(1 − ε) of the bad
        rate ε, per image or pooled as the pooling says).
      prefix: prefix length rule, "trunc" floor(δN), "sednet" int(linspace),
        or "exact" fractional δN (see :mod:`confbench.metrics.roc`).
      min_disp: GT must be > min_disp.  max_disp: GT must be < max_disp (None: no bound).
      mask: "all" (every valid GT pixel) or a mask name such as "noc".
      scale: multiplier of AUCs (100.0 or 1.0).
      holes: "intersect" (pixels where GT and input are both valid; coverage
        reported), "fill" (input holes filled with fill_holes_kitti, every
        GT pixel evaluated; rows with no valid input still excluded) or
        "zero" (AUC.py / LAF: a hole reads as disparity 0 px, so it counts as
        an error of |GT|; every GT pixel evaluated).
      d1_auc: also compute the density-D1 curve, its AUC and the closed-form
        optimal D1-AUC (SEDNet's extra figure; the criterion keys of d1: auc_d1,
        opt_auc_d1, ratio_d1, mean_d1, d1_curve). Refused together with an extra criterion d1.
      uncertainty_stats: SEDNet's uncertainty statistics, with S = -confidence
        (meaningful for methods whose confidence is a negated uncertainty in
        px, e.g. sednet's sigma): Pearson r of S and the error
        (``pearson``), mean / std of |EPE - S| (``abs_epe_minus_s_mean`` /
        ``_std``), and the share of inlier pixels under SEDNet's soft rule
        |EPE - mean| < inliers * std (``inlier_share_soft``) and hard rule
        EPE < inliers (``inlier_share_hard``); pixels with non-finite
        confidence are left out of these.
      inliers: SEDNet's ``--inliers`` (3): std multiples (soft) or px (hard).
      baselines: also report ``opt_auc_sorted``, ``opt_auc_closed`` (bad-τ /
        D1 criteria) and ``random_auc`` (expected AUC of a random order: the
        curve of the all-tied confidence), for every criterion (suffix
        ``_<name>`` for the extra ones).

    Confidence rule (one for every path, :func:`prepare_confidence`): NaN,
    +inf and -inf all count as the LOWEST confidence (-inf).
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
    d1_auc: bool = False
    extra_metrics: Tuple[str, ...] = ()
    density_zero: str = "keep"
    optimum: str = "sorted"
    uncertainty_stats: bool = False
    inliers: float = 3.0
    baselines: bool = False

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
        if self.thresholds != "prefix" and self.pooling != "per-image":
            raise ConfigError(f"protocol '{self.name}': {self.thresholds} thresholds are defined per image "
                              "(AUC.py / LAF); use pooling='per-image' or thresholds='prefix'")
        if self.thresholds != "prefix" and self.prefix == "exact":
            raise ConfigError(f"protocol '{self.name}': prefix='exact' applies to prefix thresholds only")
        if self.thresholds != "prefix" and self.ties != "exact":
            raise ConfigError(f"protocol '{self.name}': ties='{self.ties}' applies to prefix thresholds only "
                              "(percentile subsets take tied pixels together); use ties='exact'")
        if isinstance(self.extra_metrics, (str, bytes)) or not all(isinstance(m, str) for m in self.extra_metrics):
            raise ConfigError(f"protocol '{self.name}': extra_metrics must be a list of names such as "
                              "['bad3', 'd1']")
        if not isinstance(self.extra_metrics, tuple):
            object.__setattr__(self, "extra_metrics", tuple(self.extra_metrics))
        if self.d1_auc and ("d1" in [str(m).strip().lower() for m in self.extra_metrics] or self.metric == "d1"):
            raise ConfigError(f"protocol '{self.name}': d1_auc adds SEDNet's D1 figure under the columns of a "
                              "d1 criterion; drop d1 from the metrics or set d1_auc = false")
        names = [c.name for c in criteria(self)]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"protocol '{self.name}': criterion {dup[0]!r} is listed twice "
                              "(primary metric and extra_metrics must differ)")
        if self.optimum == "closed-form":
            no_cf = [c.name for c in criteria(self) if c.kind == "epe"]
            if no_cf:
                raise ConfigError(f"protocol '{self.name}': optimum='closed-form' exists for bad-tau / D1 "
                                  f"criteria only, not for {no_cf[0]!r}; use optimum='sorted'")
        if not (np.isfinite(self.inliers) and self.inliers > 0):
            raise ConfigError(f"protocol '{self.name}': inliers must be a positive number (SEDNet uses 3)")

    # -- serialisation ---------------------------------------------------
    def to_dict(self) -> Dict[str, object]:
        """Plain JSON-able dict of every field (``extra_metrics`` as a list)."""
        d = asdict(self)
        d["extra_metrics"] = list(self.extra_metrics)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, object]) -> "Protocol":
        """Inverse of :meth:`to_dict`; unknown keys raise :class:`ConfigError`.

        ``nan_confidence = "lowest"`` (a field of older run.json files with a single legal
        value) is accepted and dropped."""
        known = {f.name for f in fields(cls)}
        kw = {k: v for k, v in d.items() if not (k in _LEGACY_FIELDS and v == _LEGACY_FIELDS[k])}
        extra = sorted(set(kw) - known)
        if extra:
            raise ConfigError(f"unknown protocol field(s) {', '.join(extra)} "
                              f"(known: {', '.join(sorted(known))})")
        if isinstance(kw.get("extra_metrics"), list):
            kw["extra_metrics"] = tuple(kw["extra_metrics"])
        if "density_steps" in kw and isinstance(kw["density_steps"], float) and kw["density_steps"].is_integer():
            kw["density_steps"] = int(kw["density_steps"])
        return cls(**kw)

    # -- text --------------------------------------------------------------
    def describe(self) -> str:
        """One paragraph stating every convention (for run.json and table footers)."""
        crit = criteria(self)
        what = f"density-{crit[0].label} curves ({crit[0].meaning})"
        rng = f"GT > {self.min_disp:g} px" + ("" if self.max_disp is None else f" and GT < {self.max_disp:g} px")
        mask = "every valid GT pixel" if self.mask == "all" else f"pixels of the '{self.mask}' mask"
        if self.holes == "intersect":
            holes = ("only where the input disparity is valid too (coverage = share of those GT pixels "
                     "the input covers is reported)")
        elif self.holes == "zero":
            holes = ("with input holes read as disparity 0 px (AUC.py / LAF style: a hole counts as an "
                     "error of |GT|; coverage of the raw input reported)")
        else:
            holes = ("with input holes filled first along rows from the background side (KITTI devkit "
                     "style; rows without any valid input pixel stay excluded)")
        st = self.density_steps
        if self.thresholds == "percentile":
            order = (f"subsets keep the pixels with confidence >= its q-th percentile, q = "
                     f"{100 / st:g}, ..., {100 - 100 / st:g} (tied pixels "
                     "enter together), plus the full set and 0 at density 0; area by the trapezoid rule "
                     f"with dx = 1/{st} in AUC.py's point order")
        elif self.thresholds == "neg-percentile":
            order = (f"subsets keep the pixels with -confidence <= the q-th percentile of -confidence, "
                     f"q = {100 / st:g}, ..., 100 (tied pixels enter together; LAF evaluate.py)")
        else:
            plen = {"trunc": "floor(density x N) pixels",
                    "sednet": "int(linspace(0, N, steps + 1)) pixels (SEDNet's arithmetic)",
                    "exact": "the fractional length density x N (linear inside the next pixel)"}[self.prefix]
            tie = {"exact": "ties broken as the expected value under uniformly random tie breaking (exact)",
                   "sort": "ties kept in pixel order (stable sort; frames in sorted frame-id order)",
                   "numpy-argsort": ("order of numpy's default np.argsort(-conf) on the float32 confidences "
                                     "concatenated in sorted frame order (SEDNet's script; ties then "
                                     "depend on the numpy version)")}[self.ties]
            order = (f"pixels retained in descending confidence, prefix of {plen} at densities 0, "
                     f"1/{st}, ..., 1, value 0 at density 0; {tie}")
        if self.density_zero == "omit":
            area = f"; area by the trapezoid rule with dx = 1/{st} over densities 1/{st} ... 1 only (no density-0 point)"
        elif self.thresholds == "percentile":
            area = ""
        else:
            area = "; area by the trapezoid rule over densities 0 ... 1"
        pool = ("pooled over all pixels of all frames of a dataset" if self.pooling == "pooled"
                else "computed per image and averaged over images")
        if self.optimum == "closed-form":
            opt = ("optimal AUC from the closed form eps + (1 - eps) ln(1 - eps) of the bad rate eps"
                   + (" of each image" if self.pooling == "per-image" else " of all pixels"))
        elif self.thresholds == "prefix":
            opt = "optimal curve: the same with pixels in ascending true error"
        else:
            opt = "optimal: the same with -|error| as the confidence"
        extra = (" The density-D1 curve (error > 3 px and > 5 % of GT) is also computed, with the "
                 "optimal D1-AUC from the closed form eps + (1 - eps) ln(1 - eps)." if self.d1_auc else "")
        if len(crit) > 1:
            extra += (" Further criteria on the same order: "
                      + ", ".join(f"{c.name} ({c.meaning}; columns auc_{c.name}, opt_auc_{c.name})"
                                  for c in crit[1:]) + ".")
        if self.uncertainty_stats:
            extra += (f" SEDNet's uncertainty statistics with S = -confidence: Pearson r(S, error), "
                      f"mean/std of |EPE - S|, inlier shares (soft |EPE - mean| < {self.inliers:g} std, "
                      f"hard EPE < {self.inliers:g} px).")
        if self.baselines:
            extra += (" Baselines: the random-order AUC (all pixels tied) and both optima (sorted errors; "
                      "closed form for bad-tau / D1).")
        scale = "x 100" if self.scale == 100 else ("as a fraction" if self.scale == 1 else f"x {self.scale:g}")
        return (f"Protocol '{self.name}': {what}, {pool}; evaluated pixels: {mask} with {rng}, {holes}. "
                f"Order: {order}{area}; {opt}. AUC reported {scale} (curves unscaled); NaN and infinite "
                f"confidences count as the lowest; frames with no evaluated pixel are skipped and "
                f"counted.{extra}")


PRESETS: Dict[str, Protocol] = {
    "default": Protocol(name="default"),
    "sednet": Protocol(name="sednet", metric="epe", pooling="pooled", ties="numpy-argsort", prefix="sednet",
                       min_disp=0.0, max_disp=192.0, holes="zero", scale=100.0, d1_auc=True),
    "poggi": Protocol(name="poggi", metric="bad", tau=3.0, pooling="per-image", thresholds="percentile",
                      holes="zero", scale=1.0),
    "laf": Protocol(name="laf", metric="bad", tau=3.0, pooling="per-image", thresholds="neg-percentile",
                    min_disp=0.0, max_disp=None, holes="zero", scale=100.0, density_zero="omit",
                    optimum="closed-form"),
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


def _eval_disparity(disp: np.ndarray, protocol: Protocol) -> np.ndarray:
    """The disparity the errors are taken from: raw, hole-filled ("fill") or holes as 0 px ("zero")."""
    if protocol.holes == "fill":
        return fill_holes_kitti(disp)
    if protocol.holes == "zero":
        return np.where(np.isfinite(disp), disp, np.float32(0)).astype(np.float32, copy=False)
    return disp


def valid_pixels(gt, masks, disp, protocol: Protocol) -> np.ndarray:
    """Bool (H, W) mask of the evaluated pixels.

    GT finite and ``min_disp < GT`` (``< max_disp`` when set), inside the
    protocol's mask (``"all"`` needs none; another name must be in ``masks``,
    else :class:`MissingInputError`), and: holes "intersect" → the input
    disparity is finite too; "fill" → the disparity after
    :func:`fill_holes_kitti` is finite (pass the raw disparity; filling is
    idempotent, so an already filled one gives the same mask; use
    :func:`select_pixels` to get the filled errors); "zero" → every GT pixel
    (holes read as 0 px). ``disp=None`` applies the GT rules only (the pixels
    counted for coverage).
    """
    gt = np.asarray(gt)
    m = _gt_rule(gt, masks, protocol)
    if disp is None:
        return m
    disp = np.asarray(disp)
    if disp.shape != gt.shape:
        raise InputError(f"disparity shape {disp.shape} differs from GT shape {gt.shape}")
    return m & np.isfinite(_eval_disparity(disp, protocol))


def prepare_confidence(conf) -> np.ndarray:
    """The ONE confidence rule of every evaluation path: a float32 copy, larger = more confident,
    in which every non-finite value (NaN, +inf and -inf alike) becomes -inf, the LOWEST confidence,
    and -0.0 becomes +0.0.

    Why +inf is lowest too: a method emitting inf has not produced a usable score for that pixel
    (overflow, division by zero in a ratio measure); ranking it most confident would let a numerical
    accident decide the first densities. Float64 maps are rounded to float32 (methods produce
    float32; values closer than float32 resolution become ties, which the ties rule then handles).
    """
    c = np.array(conf, dtype=np.float32, copy=True)
    c[~np.isfinite(c)] = -np.inf
    c += np.float32(0)          # -0.0 -> +0.0 (one order key per value)
    return c


class Selection(NamedTuple):
    """The evaluated pixels of one frame, as 1-D arrays in row-major pixel order.

    ``err``: |disp − GT| in px (float32; disparity filled when holes == "fill", holes = 0 px
    when "zero"); ``conf``: float32 (:func:`prepare_confidence`) or None; ``gt``: GT in px at
    those pixels; ``valid``: the (H, W) mask; ``n_gt``: pixels passing the GT rules;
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

    ``conf`` may be None (optimal only); it is oriented larger = more confident. All maps are
    (H, W) at the frame's resolution.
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
    d = _eval_disparity(disp, protocol)
    valid = g & np.isfinite(d)
    err = np.abs(d[valid] - gt[valid]).astype(np.float32, copy=False)
    c = None if conf is None else prepare_confidence(np.asarray(conf)[valid])
    return Selection(err, c, gt[valid], valid, n_gt, coverage)
