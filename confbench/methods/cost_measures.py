"""Cost-curve confidence measures (family ``cost-volume``).

The classic measures reviewed by Hu & Mordohai, "A quantitative evaluation
of confidence measures for stereo vision", PAMI 2012 (H&M) and Poggi, Tosi &
Mattoccia, ICCV 2017 (with its C++ toolkit, fabiotosi92/Unsupervised-Confidence-Measures),
computed from the input's matching cost volume. The formulas, papers, sign
conventions and epsilons are tabulated in ``docs/cost_measures.md``.

Conventions
-----------
* Volume: float32 (D, H, W), ``cv[d, y, x]`` = cost of left (y, x) vs right
  (y, x - d), **lower = better**, +inf = undefined (partner outside the image);
  the right volume ``rcv[d, y, x]`` = right (y, x) vs left (y, x + d).
  Costs are assumed **non-negative** where a measure divides by them
  (PKR, PKRN, WMN, WMNN, DSM: documented per measure). NaN costs are
  treated like +inf (undefined).
* Curve statistics (:mod:`confbench.methods.cost_measures_kernels`): c1/d1 the
  minimum and its (smallest) index; c2/d2 the **second minimum** (smallest
  cost at d != d1); c2m/d2m the **second local minimum** (smallest strict
  local minimum at d != d1, undefined neighbours = +inf; if there is none,
  c2m = the curve's largest finite cost).
* Every output is float32 (H, W), **higher = more confident** (measures of
  ambiguity are negated), registered with ``higher_is_better=True``. A pixel
  whose curve has no finite cost gets NaN (ranked least confident).
* Measures are computed from the cost volume's own WTA (d1), not from the
  input's (possibly sub-pixel) disparity, except ZSAD (which matches image
  windows at the input disparity rounded to an integer).
* Parameters in cost units (sigma, s, eps, temperature) have defaults chosen
  for the ``adcensus`` costs (about [0, 2]); another input's volume may need
  other values (pass them as method params).
"""
from __future__ import annotations

import hashlib
from collections import OrderedDict
from typing import Dict, Optional

import cv2
import numpy as np

from ..errors import ConfigError, InputError
from . import cost_fused as _fused
from . import cost_fused_kernels as _fk
from . import cost_measures_kernels as _k
from .checks import grey_image, nonneg, positive

FAMILY = "cost-volume"
_HM = "Hu & Mordohai, PAMI 2012"
_UCM = "Poggi, Tosi & Mattoccia, ICCV 2017 (fabiotosi92/Unsupervised-Confidence-Measures)"

__all__ = ["curve_statistics", "COST_MEASURES"]

#: names of the measures registered here
COST_MEASURES = ("msm", "cur", "lc", "pkr", "pkrn", "apkr", "apkrn", "mm", "mmn", "wmn", "wmnn",
                 "mlm", "aml", "nem", "noi", "per", "dam", "lrd", "uc", "acc", "zsad",
                 "dts", "dsm", "samm")


# --------------------------------------------------------------------------- helpers

def _volume(cv, what: str = "cost volume") -> np.ndarray:
    a = np.asarray(cv)
    if a.ndim != 3 or a.shape[0] < 2 or a.size == 0:
        raise InputError(f"{what}: expected a float32 (D, H, W) volume with D >= 2, got shape {a.shape}")
    return np.ascontiguousarray(a, dtype=np.float32)



def curve_statistics(cv, local: bool = False) -> Dict[str, np.ndarray]:
    """Per-pixel statistics of the cost curves (conventions in the module docstring).

    Returns float32 maps ``c1, c2, csum, cmax`` (+ ``c2m`` with ``local``),
    int32 maps ``d1, d2, nfinite`` (+ ``d2m, nlocal``). d = -1 where undefined.
    Computed by the fused pass (:mod:`confbench.methods.cost_fused`), bitwise equal to the
    reference kernel ``cost_measures_kernels.curve_stats``.
    """
    return _stats(cv, None, local=local)


def _stats(cv, st, local=False, nb=False, exps=(), rmin=None):
    """``st`` (statistics from a batch) when it holds what is asked, else one fused pass over ``cv``
    (``rmin``: the right volume, whose per-pixel minimum is asked for)."""
    req = dict(local=bool(local), nb=bool(nb), exps=tuple(exps), rmin=rmin is not None)
    if _fused.covers(st, req):
        return st
    return _fused.statistics(_volume(cv), req, None if rmin is None else _volume(rmin, "right cost volume"))


def _undefined(st, *maps):
    """NaN where the curve has no finite cost (d1 < 0)."""
    bad = st["d1"] < 0
    for m in maps:
        m[bad] = np.nan
    return maps[0] if len(maps) == 1 else maps


def _one_cost(st):
    """NaN where the curve has fewer than 2 finite costs (no second minimum)."""
    return st["nfinite"] < 2


# --------------------------------------------------------------------------- array-level measures

def msm(cv, st=None):
    """Matching score: -c1."""
    st = _stats(cv, st)
    return _undefined(st, (-st["c1"]).astype(np.float32))


def curvature(cv, st=None):
    """CUR: c(d1-1) + c(d1+1) - 2 c1 (a missing neighbour takes the other's value)."""
    st = _stats(cv, st, nb=True)
    lo, hi = st["lo"], st["hi"]
    return (lo + hi - 2.0 * st["c1"]).astype(np.float32)


def local_curve(cv, gamma: float = 1.0, st=None):
    """LC: (max(c(d1-1), c(d1+1)) - c1) / gamma."""
    gamma = positive(gamma, "lc: gamma")
    st = _stats(cv, st, nb=True)
    lo, hi = st["lo"], st["hi"]
    return ((np.maximum(lo, hi) - st["c1"]) / np.float32(gamma)).astype(np.float32)


def peak_ratio(cv, eps: float = 1e-3, naive: bool = False, st=None):
    """PKR: (c2m + eps) / (c1 + eps); PKRN (``naive``): (c2 + eps) / (c1 + eps)."""
    eps = nonneg(eps, "pkr: eps")
    st = _stats(cv, st, local=not naive)
    top = st["c2"] if naive else st["c2m"]
    out = ((top + np.float32(eps)) / (st["c1"] + np.float32(eps))).astype(np.float32)
    out[_one_cost(st)] = np.nan
    return out


def window_mean(m, radius: int):
    """Mean of the finite values of ``m`` in a (2r+1)^2 window clipped to the image (NaN if none)."""
    if isinstance(radius, bool) or not isinstance(radius, (int, np.integer)) or radius < 0:
        raise ConfigError(f"window radius must be an integer >= 0, got {radius!r}")
    ok = np.isfinite(m)
    k = 2 * int(radius) + 1
    s = cv2.boxFilter(np.where(ok, m, 0).astype(np.float64), -1, (k, k), normalize=False,
                      borderType=cv2.BORDER_CONSTANT)
    n = cv2.boxFilter(ok.astype(np.float64), -1, (k, k), normalize=False, borderType=cv2.BORDER_CONSTANT)
    out = np.full(m.shape, np.nan, np.float32)
    good = n > 0.5
    out[good] = (s[good] / n[good]).astype(np.float32)
    return out


def margin(cv, naive: bool = False, st=None):
    """MM: c2m - c1; MMN (``naive``): c2 - c1."""
    st = _stats(cv, st, local=not naive)
    out = ((st["c2"] if naive else st["c2m"]) - st["c1"]).astype(np.float32)
    out[_one_cost(st)] = np.nan
    return out


def winner_margin(cv, naive: bool = False, st=None):
    """WMN: (c2m - c1) / sum_d c(d); WMNN (``naive``): (c2 - c1) / sum_d c(d); 0 where the sum is 0."""
    st = _stats(cv, st, local=not naive)
    num = (st["c2"] if naive else st["c2m"]) - st["c1"]
    s = st["csum"]
    out = np.where(s > 0, num / np.where(s > 0, s, 1), 0).astype(np.float32)
    out[_one_cost(st)] = np.nan
    return out


def _exp_measure(cv, mode: int, value: float, st=None):
    """The sum of exponential mode ``mode`` (``cost_measures_kernels.exp_sums``) for the measure's
    parameter ``value``, from the fused pass (float64 (H, W); NaN where no cost is finite)."""
    e = (mode, _fused.exp_scale(mode, value))
    st = _stats(cv, st, exps=(e,))
    return st[_fused.exp_key(*e)], st


def maximum_likelihood(cv, sigma: float = 0.3, st=None):
    """MLM: exp(-c1 / 2s^2) / sum_d exp(-c(d) / 2s^2) (computed as 1 / sum_d exp(-(c(d) - c1) / 2s^2))."""
    sigma = positive(sigma, "mlm: sigma")
    s, _ = _exp_measure(cv, 0, sigma, st)
    return (1.0 / s).astype(np.float32)


def attainable_likelihood(cv, sigma: float = 0.2, st=None):
    """AML: 1 / sum_d exp(-(c(d) - c1)^2 / 2s^2)."""
    sigma = positive(sigma, "aml: sigma")
    s, _ = _exp_measure(cv, 1, sigma, st)
    return (1.0 / s).astype(np.float32)


def perturbation(cv, s: float = 0.1, st=None):
    """PER: -sum_{d != d1} exp(-(c1 - c(d))^2 / s^2)."""
    s = positive(s, "per: s")
    v, _ = _exp_measure(cv, 2, s, st)
    return (-v).astype(np.float32)


def negative_entropy(cv, temperature: float = 0.18, st=None):
    """NEM: sum_d p(d) log p(d) with p = softmax(-c / T) (minus the entropy, nats).

    Default T = 0.18 = 2 * 0.3^2: the distribution MLM takes the peak of (costs in [0, 2]
    give an almost flat softmax with T = 1)."""
    t = positive(temperature, "nem: temperature")
    v, _ = _exp_measure(cv, 3, t, st)
    return v.astype(np.float32)


def number_of_minima(cv, st=None):
    """NOI: minus the number of strict local minima of the curve."""
    st = _stats(cv, st, local=True)
    return _undefined(st, (-st["nlocal"]).astype(np.float32))


def disparity_ambiguity(cv, st=None):
    """DAM: -|d1 - d2| (d2 the index of the second minimum)."""
    st = _stats(cv, st)
    out = (-np.abs(st["d1"] - st["d2"])).astype(np.float32)
    out[_one_cost(st)] = np.nan
    return out


def left_right_difference(cv, rcv, eps: float = 1e-3, st=None):
    """LRD: (c2 - c1 + eps) / (|c1 - min_d rcv(x - d1, d)| + eps)."""
    eps = nonneg(eps, "lrd: eps")
    if np.shape(rcv)[1:] != np.shape(cv)[1:] or np.ndim(rcv) != 3:
        raise InputError(f"right cost volume shape {np.shape(rcv)} does not match the left volume {np.shape(cv)}")
    st = _stats(cv, st, rmin=rcv)
    c1r = _at_match(st["rmin"], st["d1"])
    out = ((st["c2"] - st["c1"] + np.float32(eps)) / (np.abs(st["c1"] - c1r) + np.float32(eps))).astype(np.float32)
    out[_one_cost(st)] = np.nan
    return out


def _at_match(rmin, d1):
    """rmin[y, x - d1(y, x)] (the right view's best cost at the matched pixel); NaN where d1 < 0,
    x - d1 < 0 or no right cost is finite (as ``cost_measures_kernels.right_min_at_match``)."""
    H, W = d1.shape
    xs = np.arange(W)[None, :] - d1
    ok = (d1 >= 0) & (xs >= 0)
    out = np.full((H, W), np.nan, np.float32)
    yy = np.broadcast_to(np.arange(H)[:, None], (H, W))
    v = rmin[yy[ok], xs[ok]]
    out[ok] = np.where(v < np.inf, v, np.nan)
    return out


def uniqueness_constraint(cv, asymmetric: bool = False, st=None):
    """UC (binary): 1 for the lowest-cost left pixel among those matching the same right
    pixel; ACC (``asymmetric``): 1 for the largest-disparity one only if it also has the lowest cost."""
    st = _stats(cv, st)
    out = np.empty(st["d1"].shape, np.float32)
    _k.uniqueness(st["d1"], st["c1"], 1 if asymmetric else 0, out)
    return out



def zero_mean_sad(left, right, disparity, radius: int = 2):
    """ZSAD: minus the mean zero-mean absolute difference of the windows at d = round(disparity)."""
    if isinstance(radius, bool) or not isinstance(radius, (int, np.integer)) or radius < 0:
        raise ConfigError(f"zsad: radius must be an integer >= 0, got {radius!r}")
    gl, gr = (grey_image(left, "left image").astype(np.float64), grey_image(right, "right image").astype(np.float64))
    disp = np.asarray(disparity, dtype=np.float64)
    if gl.shape != disp.shape or gr.shape != disp.shape:
        raise InputError(f"zsad: images {gl.shape}/{gr.shape} and disparity {disp.shape} differ in size")
    out = np.empty(disp.shape, np.float64)
    r = int(radius)
    _fused._run(lambda y0, y1: _k.zsad(gl, gr, disp, r, y0, y1, out), disp.shape[0], _fused.threads())
    return (-out).astype(np.float32)


# self-matching (distinctiveness) ---------------------------------------------------------------

_SELF_CACHE: "OrderedDict[tuple, np.ndarray]" = OrderedDict()
_SELF_CACHE_SIZE = 4


def _self_params(params: Optional[dict]) -> dict:
    p = dict(params or {})
    p.pop("threads", None)
    return p


def self_volumes(img, max_offset: int, params: Optional[dict] = None) -> np.ndarray:
    """The image's self-matching volume ``pos`` (T+1, H, W) for DTS / DSM / SAMM
    (:func:`confbench.inputs.adcensus.self_matching_pos`; the offset -t curve is it re-indexed),
    on the fused pass's threads."""
    from ..inputs.adcensus import self_matching_pos

    return self_matching_pos(img, max_offset, _self_params(params), threads=_fused.threads())


def distinctiveness_map(img, max_offset: int, params: Optional[dict] = None, volumes=None) -> np.ndarray:
    """DTS: min over offsets 1..T (both directions) of the image's AD-Census self-matching cost.

    Memoised on the image *content* (blake2b of its bytes), T and the cost
    parameters, so DSM's two maps and DTS on the same frame are computed once.
    ``volumes``: the image's ``pos`` from :func:`self_volumes` when the caller has it.
    """
    a = np.ascontiguousarray(np.asarray(img))
    key = (hashlib.blake2b(a.tobytes(), digest_size=16).hexdigest(), a.shape, str(a.dtype), int(max_offset),
           tuple(sorted(_self_params(params).items())))
    if key in _SELF_CACHE:
        _SELF_CACHE.move_to_end(key)
        return _SELF_CACHE[key]
    pos = volumes if volumes is not None else self_volumes(a, max_offset, params)
    dts = np.empty(pos.shape[1:], np.float32)
    _fused._run(lambda y0, y1: _fk.dts_rows(pos, y0, y1, dts), pos.shape[1], _fused.threads())
    _SELF_CACHE[key] = dts
    while len(_SELF_CACHE) > _SELF_CACHE_SIZE:
        _SELF_CACHE.popitem(last=False)
    return dts


def _offset(cv, max_offset):
    D = int(np.asarray(cv).shape[0])
    if max_offset is None:
        return max(1, D // 2)
    if isinstance(max_offset, bool) or not isinstance(max_offset, (int, np.integer)) or max_offset < 1:
        raise ConfigError(f"max_offset must be an integer >= 1 (or None = D // 2), got {max_offset!r}")
    return int(max_offset)


def distinctive_similarity(cv, left, right, max_offset=None, eps: float = 1e-3, cost_params=None, st=None):
    """DSM: (DTS_L(x) * DTS_R(x - d1) + eps) / (c1^2 + eps)."""
    eps = nonneg(eps, "dsm: eps")
    T = _offset(cv, max_offset)
    st = _stats(cv, st)
    dl = distinctiveness_map(left, T, cost_params)
    dr = distinctiveness_map(right, T, cost_params)
    H, W = dl.shape
    if (H, W) != np.shape(cv)[1:]:
        raise InputError(f"dsm: images {dl.shape} and cost volume {np.shape(cv)} differ in size")
    xs = np.arange(W)[None, :] - st["d1"]
    ok = (st["d1"] >= 0) & (xs >= 0)
    drx = np.full((H, W), np.nan, np.float32)
    yy = np.broadcast_to(np.arange(H)[:, None], (H, W))
    drx[ok] = dr[yy[ok], xs[ok]]
    out = ((dl * drx + np.float32(eps)) / (st["c1"] ** 2 + np.float32(eps))).astype(np.float32)
    out[~ok] = np.nan
    return out


def self_aware_matching(cv, left, max_offset=None, cost_params=None, st=None, volumes=None):
    """SAMM: correlation of the left-right curve with the left-left curve aligned at d1
    (``volumes``: the left image's ``pos`` from :func:`self_volumes` when the caller has it)."""
    cv = _volume(cv)
    T = _offset(cv, max_offset)
    pos = volumes if volumes is not None else self_volumes(left, T, cost_params)
    if pos.shape[1:] != cv.shape[1:]:
        raise InputError(f"samm: image {pos.shape[1:]} and cost volume {cv.shape} differ in size")
    st = _stats(cv, st)
    out = np.empty(cv.shape[1:], np.float64)
    d1 = st["d1"]
    # bitwise cost_measures_kernels.samm (the tests' reference), row bands on the fused pass's threads
    _fused._run(lambda a, b: _fk.samm_rows(cv, pos, d1, a, b, out), cv.shape[1], _fused.threads())
    return out.astype(np.float32)
