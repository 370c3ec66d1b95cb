"""The hand-crafted measures as registered methods: one adapter per measure of
:mod:`confbench.methods.handcrafted` (inputs -> the measure's arrays, errors with the frame)."""
from __future__ import annotations

from typing import Optional

from .base import register_method
from .checks import call_in_context
from .handcrafted import (FAMILY, _HM, _PTM, centre_deviation, disparity_agreement, disparity_range,
                          disparity_scattering, disparity_variance, distance_to_border,
                          distance_to_discontinuity, distance_to_edges,
                          distance_to_left_border, gradient_magnitude, image_texture,
                          left_right_consistency, median_binary, median_deviation,
                          uniqueness_disparity)


def _register(name, needs, provenance, adapter):
    return register_method(name, family=FAMILY, needs=needs, higher_is_better=True,
                           provenance=provenance)(adapter)


_D = ("disparity",)


def _m_da(inputs, radius: int = 5, tol: float = 1.0):
    """Disparity agreement: share of window neighbours within tol (1 px) of the centre (higher = more confident)."""
    return call_in_context(inputs, disparity_agreement, inputs.disparity, radius, tol)


def _m_ds(inputs, radius: int = 5):
    """Disparity scattering: -log(distinct rounded disparities / valid window pixels) (higher = more confident)."""
    return call_in_context(inputs, disparity_scattering, inputs.disparity, radius)


def _m_mdd(inputs, radius: int = 5):
    """Median deviation: -|d - window median| in px (higher = more confident)."""
    return call_in_context(inputs, median_deviation, inputs.disparity, radius)


def _m_med(inputs, radius: int = 5, threshold: float = 3.0):
    """Median check: 1 if |d - window median| <= 3 px else 0 (higher = more confident)."""
    return call_in_context(inputs, median_binary, inputs.disparity, radius, threshold)


def _m_var(inputs, radius: int = 5):
    """Variance: minus the window variance of disparity, px^2 (higher = more confident)."""
    return call_in_context(inputs, disparity_variance, inputs.disparity, radius)


def _m_dvar(inputs, radius: int = 5):
    """Centre deviation: minus the mean squared difference of the window to the centre disparity, px^2."""
    return call_in_context(inputs, centre_deviation, inputs.disparity, radius)


def _m_rng(inputs, radius: int = 5):
    """Range: minus (max - min) of the window disparities, px (higher = more confident)."""
    return call_in_context(inputs, disparity_range, inputs.disparity, radius)


def _m_dvm(inputs):
    """Gradient magnitude: minus |grad d| in px/px (higher = smoother = more confident)."""
    return call_in_context(inputs, gradient_magnitude, inputs.disparity)


def _m_dtd(inputs, threshold: float = 1.0, saturate: Optional[float] = None):
    """Distance to disparity discontinuities (jumps > 1 px), px (higher = more confident)."""
    return call_in_context(inputs, distance_to_discontinuity, inputs.disparity, threshold, saturate)


def _m_db(inputs, saturate: Optional[float] = None):
    """Distance to the image border, px (higher = more confident)."""
    return call_in_context(inputs, distance_to_border, inputs.disparity, saturate)


def _m_dlb(inputs, saturate: Optional[float] = None):
    """Distance to the left border saturated at ndisp (or the max disparity), px (higher = more confident)."""
    if saturate is None and inputs.ndisp:
        saturate = inputs.ndisp
    return call_in_context(inputs, distance_to_left_border, inputs.disparity, saturate)


def _m_lrc(inputs, interp: str = "nearest"):
    """Left-right consistency: -|d_L(x) - d_R(x - d_L(x))| in px (higher = more confident)."""
    return call_in_context(inputs, left_right_consistency, inputs.disparity, inputs.right_disparity, interp)


def _m_ucd(inputs):
    """Uniqueness: minus the number of other row pixels mapping to the same right pixel (higher = more confident)."""
    return call_in_context(inputs, uniqueness_disparity, inputs.disparity)


def _m_dte(inputs, low: float = 50.0, high: float = 150.0, saturate: Optional[float] = None):
    """Distance to Canny edges of the left image, px (higher = more confident)."""
    return call_in_context(inputs, distance_to_edges, inputs.disparity, inputs.left_image, low, high, saturate)


def _m_tex(inputs, radius: int = 5):
    """Image texture: mean left-image Sobel magnitude in the window (higher = more confident)."""
    return call_in_context(inputs, image_texture, inputs.disparity, inputs.left_image, radius)


for _name, _needs, _prov, _fn in [
    ("da", _D, _PTM, _m_da),
    ("ds", _D, _PTM, _m_ds),
    ("mdd", _D, "Spyropoulos et al. CVPR 2014; " + _PTM, _m_mdd),
    ("med", _D, _PTM, _m_med),
    ("var", _D, "Haeusler et al. CVPR 2013; " + _PTM, _m_var),
    ("dvar", _D, "confbench variant of VAR (deviation from the centre)", _m_dvar),
    ("rng", _D, "confbench extra (window disparity range)", _m_rng),
    ("dvm", _D, "disparity gradient magnitude (confbench definition)", _m_dvm),
    ("dtd", _D, _HM, _m_dtd),
    ("db", _D, "Spyropoulos et al. CVPR 2014; " + _PTM, _m_db),
    ("dlb", _D, _PTM, _m_dlb),
    ("lrc", ("disparity", "right_disparity"), _HM, _m_lrc),
    ("ucd", _D, _HM, _m_ucd),
    ("dte", ("disparity", "left_image"), "Haeusler et al. CVPR 2013; " + _PTM, _m_dte),
    ("tex", ("disparity", "left_image"), "confbench extra (left-image texture)", _m_tex),
]:
    _register(_name, _needs, _prov, _fn)
del _name, _needs, _prov, _fn

#: the registered names, all family "hand-crafted" and ``higher_is_better=True``
