"""Error criteria of a protocol: the primary one (columns ``auc``, ``opt_auc``, ``curve``) and the
extra ones (``auc_<name>``, ``opt_auc_<name>``, ``<name>_curve``): ``epe`` (px), ``bad<tau>``
(share of pixels with error > tau px) and ``d1`` (KITTI: error > 3 px and > 5 % of GT)."""
from __future__ import annotations

import re
from typing import Dict, List, NamedTuple, Tuple

import numpy as np

from ..errors import ConfigError, InputError
from .disparity import d1_indicator


class Criterion(NamedTuple):
    """One error criterion. ``name``: "epe", "bad<τ>" or "d1"; ``key``: "" for the primary one
    (columns auc, opt_auc, curve), else ``name`` (columns auc_<name>, curves <name>_curve)."""

    name: str
    kind: str          # "epe" | "bad" | "d1"
    tau: float
    key: str

    @property
    def label(self) -> str:
        return {"epe": "EPE", "bad": f"bad-{self.tau:g}", "d1": "D1"}[self.kind]

    @property
    def meaning(self) -> str:
        if self.kind == "epe":
            return "mean absolute disparity error of the retained pixels, px"
        if self.kind == "bad":
            return f"share of retained pixels with error > {self.tau:g} px"
        return "share of retained pixels with error > 3 px and > 5 % of GT"

    def suffix(self, base: str) -> str:
        """Column name of ``base`` ("auc", "opt_auc", ...) for this criterion."""
        return base if not self.key else f"{base}_{self.key}"

    def curve_key(self, base: str = "curve") -> str:
        """Curve key: ``curve`` / ``opt_curve`` for the primary, ``<name>_curve`` / ``<name>_opt_curve``."""
        return base if not self.key else f"{self.key}_{base}"


_BAD_RE = re.compile(r"^bad(\d+(?:\.\d+)?)?$")


def parse_criterion(name: str, default_tau: float = 3.0) -> Tuple[str, float]:
    """``"epe"`` -> ("epe", tau), ``"bad3"`` / ``"bad0.5"`` -> ("bad", τ), ``"bad"`` -> ("bad", default_tau),
    ``"d1"`` -> ("d1", 3). Anything else raises :class:`ConfigError`."""
    n = str(name).strip().lower()
    if n in ("epe", "d1"):
        return n, float(default_tau)
    m = _BAD_RE.match(n)
    if m:
        return "bad", float(m.group(1)) if m.group(1) else float(default_tau)
    raise ConfigError(f"unknown error criterion {name!r}: use epe, bad<tau> (e.g. bad3, bad0.5) or d1")


def _crit_name(kind: str, tau: float) -> str:
    return "bad" + f"{tau:g}" if kind == "bad" else kind


def criteria(p) -> List[Criterion]:
    """The primary criterion (key "") followed by the extra ones of protocol ``p``, in order."""
    out = [Criterion(_crit_name(p.metric, p.tau), p.metric, float(p.tau), "")]
    for e in p.extra_metrics:
        kind, tau = parse_criterion(e, p.tau)
        out.append(Criterion(_crit_name(kind, tau), kind, tau, _crit_name(kind, tau)))
    return out


def parse_metrics(text: str) -> Dict[str, object]:
    """``--metric epe,bad3,d1`` -> protocol overrides ``{"metric": "epe", "extra_metrics": ("bad3", "d1")}``
    (with ``tau`` when the primary is a bad-τ criterion)."""
    names = [x.strip() for x in str(text).split(",") if x.strip()]
    if not names:
        raise ConfigError("--metric needs at least one criterion (epe, bad<tau>, d1)")
    kind, tau = parse_criterion(names[0])
    over: Dict[str, object] = {"metric": kind}
    if kind == "bad":
        over["tau"] = tau
    extras = []
    for n in names[1:]:
        k, t = parse_criterion(n, tau)
        extras.append(_crit_name(k, t))
    over["extra_metrics"] = tuple(extras)
    return over


def criterion_values(err, crit: Criterion, gt=None) -> np.ndarray:
    """Values averaged along a curve: ``err`` (px, its own float dtype) for "epe", the float32
    indicator ``err > tau`` for "bad", the float32 D1 indicator (needs ``gt``) for "d1"."""
    e = np.asarray(err).ravel()
    if crit.kind == "epe":
        return e
    if crit.kind == "bad":
        return (e > crit.tau).astype(np.float32)
    if gt is None:
        raise InputError(f"criterion '{crit.name}' needs the GT values at the evaluated pixels (gt=...)")
    return d1_indicator(e, np.asarray(gt).ravel()).astype(np.float32)
