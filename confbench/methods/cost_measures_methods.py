"""The cost-curve measures as registered methods: one adapter per measure of
:mod:`confbench.methods.cost_measures` (inputs -> the measure's arrays, errors with the frame)."""
from __future__ import annotations

from typing import Optional

from . import cost_fused as _fused
from .base import register_method
from .checks import call_in_context
from .cost_measures import (FAMILY, _HM, _UCM, _offset, _self_params, attainable_likelihood, curvature,
                            disparity_ambiguity, distinctive_similarity, distinctiveness_map,
                            left_right_difference, local_curve, margin, maximum_likelihood, msm,
                            negative_entropy, number_of_minima, peak_ratio, perturbation,
                            self_aware_matching, self_volumes, uniqueness_constraint, window_mean,
                            winner_margin, zero_mean_sad)


_CV = ("cost_volume",)


def _info():
    return {"kernel": _fused.KERNEL, "timing": _fused.TIMING}


_SELF_SLOT = "cost_self_volumes"


def _self_key(inputs, max_offset, cost_params):
    return (id(inputs.left_image), id(inputs.cost_volume), _offset(inputs.cost_volume, max_offset),
            repr(sorted(_self_params(cost_params).items())))


def _batch(inputs, methods):
    """The cost measures' shared work on one frame: the fused pass over the volume
    (:func:`confbench.methods.cost_fused.run_batch`) and, when SAMM runs with DTS or DSM on the same
    offsets and cost parameters, the left image's self-matching volumes once for all of them."""
    _fused.run_batch(inputs, methods)
    samm = [m for m in methods if m.name == "samm"]
    if not samm or inputs.left_image is None or inputs.cost_volume is None:
        return
    p = samm[0].params
    key = _self_key(inputs, p["max_offset"], p["cost_params"])
    if not any(m.name in ("dts", "dsm") and _self_key(inputs, m.params["max_offset"], m.params["cost_params"]) == key
               for m in methods):
        return
    vols = self_volumes(inputs.left_image, key[2], p["cost_params"])
    distinctiveness_map(inputs.left_image, key[2], p["cost_params"], volumes=vols)  # DTS_L memo
    inputs.extra[_SELF_SLOT] = {"key": key, "volumes": vols}


def _reg(name, needs, provenance, batch=True):
    return register_method(name, family=FAMILY, needs=needs, higher_is_better=True, provenance=provenance,
                           info=_info if batch else None, batch=_batch if batch else None)


def _st(inputs, name, **params):
    """The statistics of the frame's fused pass for method ``name`` (None: not batched, compute)."""
    return _fused.cached(inputs, _fused.request_of(name, params))


def _self_vols(inputs, max_offset, cost_params):
    slot = inputs.extra.get(_SELF_SLOT)
    return slot["volumes"] if slot and slot["key"] == _self_key(inputs, max_offset, cost_params) else None


@_reg("msm", _CV, _HM)
def _m_msm(inputs):
    """MSM matching score: -c1, minus the minimum cost (higher = more confident)."""
    return call_in_context(inputs, msm, inputs.cost_volume, st=_st(inputs, "msm"))


@_reg("cur", _CV, _HM)
def _m_cur(inputs):
    """CUR curvature: c(d1-1) + c(d1+1) - 2 c1 at the cost minimum (higher = more confident)."""
    return call_in_context(inputs, curvature, inputs.cost_volume, st=_st(inputs, "cur"))


@_reg("lc", _CV, "Wedel et al. 2009; " + _UCM)
def _m_lc(inputs, gamma: float = 1.0):
    """LC local curve: (max(c(d1-1), c(d1+1)) - c1) / gamma (higher = more confident)."""
    return call_in_context(inputs, local_curve, inputs.cost_volume, gamma, st=_st(inputs, "lc"))


@_reg("pkr", _CV, _HM)
def _m_pkr(inputs, eps: float = 1e-3):
    """PKR peak ratio: (c2m + eps) / (c1 + eps), c2m the second local minimum (higher = more confident)."""
    return call_in_context(inputs, peak_ratio, inputs.cost_volume, eps, False, st=_st(inputs, "pkr"))


@_reg("pkrn", _CV, _HM)
def _m_pkrn(inputs, eps: float = 1e-3):
    """PKRN naive peak ratio: (c2 + eps) / (c1 + eps), c2 the second minimum (higher = more confident)."""
    return call_in_context(inputs, peak_ratio, inputs.cost_volume, eps, True, st=_st(inputs, "pkrn"))


@_reg("apkr", _CV, "Kim et al., TIP 2017; " + _UCM)
def _m_apkr(inputs, radius: int = 12, eps: float = 1e-3):
    """APKR: mean of PKR over a (2r+1)^2 window (r = 12) (higher = more confident)."""
    return call_in_context(inputs, lambda: window_mean(peak_ratio(inputs.cost_volume, eps, False, _st(inputs, "apkr")), radius))


@_reg("apkrn", _CV, "Kim et al., TIP 2017; " + _UCM)
def _m_apkrn(inputs, radius: int = 12, eps: float = 1e-3):
    """APKRN: mean of PKRN over a (2r+1)^2 window (r = 12) (higher = more confident)."""
    return call_in_context(inputs, lambda: window_mean(peak_ratio(inputs.cost_volume, eps, True, _st(inputs, "apkrn")), radius))


@_reg("mm", _CV, _HM)
def _m_mm(inputs):
    """MM maximum margin: c2m - c1, second local minimum (higher = more confident)."""
    return call_in_context(inputs, margin, inputs.cost_volume, False, st=_st(inputs, "mm"))


@_reg("mmn", _CV, _HM)
def _m_mmn(inputs):
    """MMN naive maximum margin: c2 - c1, second minimum (higher = more confident)."""
    return call_in_context(inputs, margin, inputs.cost_volume, True, st=_st(inputs, "mmn"))


@_reg("wmn", _CV, _HM)
def _m_wmn(inputs):
    """WMN winner margin: (c2m - c1) / sum of costs (higher = more confident)."""
    return call_in_context(inputs, winner_margin, inputs.cost_volume, False, st=_st(inputs, "wmn"))


@_reg("wmnn", _CV, _HM)
def _m_wmnn(inputs):
    """WMNN naive winner margin: (c2 - c1) / sum of costs (higher = more confident)."""
    return call_in_context(inputs, winner_margin, inputs.cost_volume, True, st=_st(inputs, "wmnn"))


@_reg("mlm", _CV, _HM)
def _m_mlm(inputs, sigma: float = 0.3):
    """MLM maximum likelihood: softmax weight of c1 with exp(-c / 2 sigma^2) (higher = more confident)."""
    return call_in_context(inputs, maximum_likelihood, inputs.cost_volume, sigma, st=_st(inputs, "mlm", sigma=sigma))


@_reg("aml", _CV, _HM)
def _m_aml(inputs, sigma: float = 0.2):
    """AML attainable max. likelihood: 1 / sum exp(-(c - c1)^2 / 2 sigma^2) (higher = more confident)."""
    return call_in_context(inputs, attainable_likelihood, inputs.cost_volume, sigma, st=_st(inputs, "aml", sigma=sigma))


@_reg("nem", _CV, _HM)
def _m_nem(inputs, temperature: float = 0.18):
    """NEM negative entropy of softmax(-c / T), T = 0.18 (MLM's distribution), nats (higher = more confident)."""
    return call_in_context(inputs, negative_entropy, inputs.cost_volume, temperature,
                           st=_st(inputs, "nem", temperature=temperature))


@_reg("noi", _CV, _HM)
def _m_noi(inputs):
    """NOI: minus the number of local minima of the cost curve (higher = more confident)."""
    return call_in_context(inputs, number_of_minima, inputs.cost_volume, st=_st(inputs, "noi"))


@_reg("per", _CV, _HM)
def _m_per(inputs, s: float = 0.1):
    """PER perturbation: -sum over d != d1 of exp(-(c1 - c)^2 / s^2) (higher = more confident)."""
    return call_in_context(inputs, perturbation, inputs.cost_volume, s, st=_st(inputs, "per", s=s))


@_reg("dam", _CV, _UCM)
def _m_dam(inputs):
    """DAM disparity ambiguity: -|d1 - d2|, d2 the second minimum's index (higher = more confident)."""
    return call_in_context(inputs, disparity_ambiguity, inputs.cost_volume, st=_st(inputs, "dam"))


@_reg("lrd", ("cost_volume", "right_cost_volume"), _HM)
def _m_lrd(inputs, eps: float = 1e-3):
    """LRD left-right difference: (c2 - c1 + eps) / (|c1 - c1 of the right match| + eps) (higher = more confident)."""
    return call_in_context(inputs, left_right_difference, inputs.cost_volume, inputs.right_cost_volume, eps,
                           st=_st(inputs, "lrd"))


@_reg("uc", _CV, "Di Stefano et al. 2004; " + _HM)
def _m_uc(inputs):
    """UC uniqueness constraint (binary): 1 if lowest cost among the pixels sharing its right match."""
    return call_in_context(inputs, uniqueness_constraint, inputs.cost_volume, False, st=_st(inputs, "uc"))


@_reg("acc", _CV, _HM + " (asymmetric consistency check)")
def _m_acc(inputs):
    """ACC asymmetric consistency (binary): 1 if largest disparity and lowest cost among pixels sharing its right match."""
    return call_in_context(inputs, uniqueness_constraint, inputs.cost_volume, True, st=_st(inputs, "acc"))


@_reg("zsad", ("disparity", "left_image", "right_image"), "Haeusler et al., CVPR 2013; " + _UCM, batch=False)
def _m_zsad(inputs, radius: int = 2):
    """ZSAD: minus the mean zero-mean absolute difference of 5x5 grey windows at the input disparity."""
    return call_in_context(inputs, zero_mean_sad, inputs.left_image, inputs.right_image, inputs.disparity, radius)


@_reg("dts", ("cost_volume", "left_image"), "Manduchi & Tomasi 1999; " + _HM)
def _m_dts(inputs, max_offset: Optional[int] = None, cost_params: Optional[dict] = None):
    """DTS distinctiveness: minimum AD-Census self-matching cost over offsets 1..D/2 (higher = more confident)."""
    def run():
        T = _offset(inputs.cost_volume, max_offset)
        return distinctiveness_map(inputs.left_image, T, cost_params)
    return call_in_context(inputs, run)


@_reg("dsm", ("cost_volume", "left_image", "right_image"), "Yoon & Kweon 2007; " + _HM)
def _m_dsm(inputs, max_offset: Optional[int] = None, eps: float = 1e-3, cost_params: Optional[dict] = None):
    """DSM distinctive similarity: (DTS_L * DTS_R(match) + eps) / (c1^2 + eps) (higher = more confident)."""
    return call_in_context(inputs, distinctive_similarity, inputs.cost_volume, inputs.left_image, inputs.right_image,
                           max_offset, eps, cost_params, st=_st(inputs, "dsm"))


@_reg("samm", ("cost_volume", "left_image"), "Mordohai 2009; " + _HM)
def _m_samm(inputs, max_offset: Optional[int] = None, cost_params: Optional[dict] = None):
    """SAMM self-aware matching: correlation of the cost curve with the self-matching curve (higher = more confident)."""
    return call_in_context(inputs, self_aware_matching, inputs.cost_volume, inputs.left_image, max_offset, cost_params,
                           st=_st(inputs, "samm"), volumes=_self_vols(inputs, max_offset, cost_params))
