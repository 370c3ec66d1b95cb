"""DDCV, Disparity-Depth Consistency Voting (spec: docs ddcv.md), in two named variants.

``ddcv`` (variant *paper*)
    The method as the paper describes it. For a pixel p and a window neighbour q,
    ``dR = R(p) - R(q)`` and ``dD = D(p) - D(q)``. Vote ``v = F_RC * F_VC`` with
    ``F_RC = [dR * dD >= 0]`` (the float32 product, as typeset; a product that underflows to
    ±0, i.e. |dR·dD| < 1.4e-45, counts as agreement) and, with
    ``gamma`` the global scale and ``sigma`` (= 2):

    * ``vc="prose"`` (default, the paper's text and the authors' code):
      ``F_VC = Θ(Θ(γ·s − |dR|)·(σ_m − |dD|)) · Θ(Θ(|dR| − γ·σ_j)·(|dD| − j))``, i.e. where
      the relative depth is *stable* (``|dR| <= gamma*stable_scale``) the disparity must be
      mild (``|dD| <= mild_px``, default sigma); where it is *discontinuous*
      (``|dR| >= gamma*jump_scale``, default gamma*sigma) the disparity must vary
      (``|dD| >= jump_px``, default 1 px); otherwise no constraint.
    * ``vc="as-printed"``: the typeset equation taken literally,
      ``F_VC = Θ(Θ(|dR| − γσ)·(1 − |dD|)) · Θ(Θ(γ − |dR|)·(|dD| − σ))``: where the relative
      depth is discontinuous the disparity must be FLAT (``|dD| <= jump_px``) and where it is
      stable the disparity must JUMP (``|dD| >= mild_px``). On a smooth scene whose disparity
      follows the prior this rejects almost every pair, so its confidence is lower than the
      prose reading's wherever the scene is locally smooth.

    ``Θ(x) = 1 if x >= 0``. Neighbours: the ``(2·radius+1)²−1`` window offsets times
    ``dilation`` (11×11, dilation 1 by default) inside the image with finite D and R;
    ``m`` is their number. ``C(p) = sum(v) / m`` (uniform weights) or
    ``sum(w·v) / sum(w)`` (``weights="gaussian"``). With ``count_centre=True`` the centre is an
    extra always-positive vote (``(sum v + 1) / (m + 1)``), which changes no ranking among
    pixels with equal m. Invalid centre (non-finite D or R) → 0; no valid neighbour → 0.
    ``gamma = Σ|dR| / Σ|dD|`` over all valid window pairs of the image (each unordered pair
    once, which leaves the ratio unchanged; per-pixel partial sums in float32, row and image
    totals in float64). ``gamma_radius`` selects a different dilation-1 window for it;
    ``gamma=`` fixes it. Thresholds are compared in float32.

``ddcv-ref`` (variant *reference*)
    What the authors' code computes (CwLiuzzZ/Un-ViTAStereo, ``LoRa_Window_Vote_test`` called
    by ``component_generate``): 13×13 taps with dilation 4, ``dR = R(q) - R(p)``,
    ``dD = D(q) - D(p)``; a neighbour votes AGAINST p when ``|dR| > 0.67γ`` and ``dD`` has the
    opposite sign of ``dR``, or ``|dR| > 2γ`` and ``|dD| < 1``, or ``|dR| < γ`` and
    ``|dD| > 2``. Weights ``exp(−a²/σs²)·exp(−b²/σs²) = exp(−(a² + b²)/σs²)`` in tap units
    (σs = 10), normalised over the valid taps *including the centre*;
    ``C = 1 − Σ w·against / Σ w``. ``gamma`` = mean over the map of the |3×3-neighbour
    differences| of R (replicate border, invalid D counted as 0, as the authors' code sees it)
    over the same mean for D. A tap is valid when it is inside the image with finite D > 0
    (and finite R: a NaN prior, which the authors' code never gets, makes the tap invalid and
    is left out of the R mean). Invalid centre → 0 (the authors' code computes a meaningless
    score there); no valid tap → 0. Against-votes are symmetric in (p, q), so each unordered
    pair is evaluated once; the against-weights are summed as exact integers (each weight
    rounded to a multiple of 2**-22 for 13×13 taps; see ``ref_weights_int``) and ``Σ w`` over
    valid taps is a separable float64 sum of the unrounded weights.
    Left-right step (``lr_check=True`` and a right disparity given): the right disparity is
    warped to the left view the authors' way (bilinear, zero outside, sample position
    ``x − D_L·(W−1)/W``), and the pixels whose ``|D_L − warp(D_R)|`` exceeds the
    ``lr_quantile`` (0.85) quantile of that difference over the valid left pixels get
    confidence 0 (score 1).

Units: D in pixels (larger = closer, NaN = invalid), R relative inverse depth (larger =
closer unless ``prior_orientation="farther"``, which negates it). Output float32 (H, W) in
[0, 1], higher = more confident.

Package layout: :mod:`.params` (validation, windows, weights), :mod:`.reference` (the plain
NumPy description), :mod:`.kernels_numba` (numba kernels), :mod:`.irgen` (LLVM IR of the
explicit-SIMD kernels, AVX-512 and AVX2 designs), :mod:`.jit` (their compilation),
:mod:`.runtime` (thread pool and pipelines), :mod:`.dispatch` (which backend runs on this
host: :func:`.dispatch.selected_backend`), :mod:`.paper` / :mod:`.refvariant` (the public
functions ``ddcv_confidence`` / ``ddcv_ref_confidence``); this module registers the methods.
All backends give bitwise-identical output: vote counts and the reference variant's
against-weights are exact integers, and every float sum (gamma sums, Gaussian-weight sums) is
accumulated in the same per-pixel order by every backend.
"""
from __future__ import annotations

from pathlib import Path

from typing import Optional

from ..base import register_method
from . import dispatch
from .paper import ddcv_confidence, resolve_backend
from .params import paper_spec
from .refvariant import ddcv_ref_confidence, resolve_ref_backend

# --------------------------------------------------------------------------------------------
# registration
# --------------------------------------------------------------------------------------------
_PROV = ("Liu et al., 'Integrating Disparity Confidence Estimation into Relative Depth "
         "Prior-Guided Unsupervised Stereo Matching', IEEE TCSVT; code: CwLiuzzZ/Un-ViTAStereo")


@register_method("ddcv", family="prior-guided", needs={"disparity", "reldepth"},
                 higher_is_better=True, provenance=_PROV + " (paper variant)")
def ddcv(inputs, radius: int = 5, dilation: int = 1, sigma: float = 2.0, vc: str = "prose",
         stable_scale: float = 1.0, jump_scale: Optional[float] = None,
         mild_px: Optional[float] = None, jump_px: float = 1.0, weights: str = "uniform",
         spatial_sigma: float = 10.0, gamma: Optional[float] = None,
         gamma_radius: Optional[int] = None, count_centre: bool = False,
         prior_orientation: str = "closer", backend: str = "numba"):
    """DDCV (paper variant): share of 11×11 neighbours whose disparity step agrees with the relative-depth prior."""
    return ddcv_confidence(inputs.disparity, inputs.reldepth, radius=radius, dilation=dilation,
                           sigma=sigma, vc=vc, stable_scale=stable_scale, jump_scale=jump_scale,
                           mild_px=mild_px, jump_px=jump_px, weights=weights,
                           spatial_sigma=spatial_sigma, gamma=gamma, gamma_radius=gamma_radius,
                           count_centre=count_centre, prior_orientation=prior_orientation,
                           backend=backend)


@register_method("ddcv-ref", family="prior-guided", needs={"disparity", "reldepth"},
                 optional_needs={"right_disparity"},  # its left-right step runs when the input has a right view
                 higher_is_better=True, provenance=_PROV + " (LoRa_Window_Vote_test, reference variant)")
def ddcv_ref(inputs, radius: int = 6, dilation: int = 4, direction_factor: float = 0.67,
             jump_factor: float = 2.0, stable_factor: float = 1.0, flat_px: float = 1.0,
             jump_px: float = 2.0, weights: str = "gaussian", spatial_sigma: float = 10.0,
             gamma: Optional[float] = None, gamma_radius: int = 1, lr_check: bool = True,
             lr_quantile: float = 0.85, prior_orientation: str = "closer", backend: str = "numba"):
    """DDCV (authors' code variant): Gaussian-weighted 13×13 dilated vote, optional left-right check."""
    return ddcv_ref_confidence(inputs.disparity, inputs.reldepth, inputs.right_disparity,
                               radius=radius, dilation=dilation, direction_factor=direction_factor,
                               jump_factor=jump_factor, stable_factor=stable_factor,
                               flat_px=flat_px, jump_px=jump_px, weights=weights,
                               spatial_sigma=spatial_sigma, gamma=gamma, gamma_radius=gamma_radius,
                               lr_check=lr_check, lr_quantile=lr_quantile,
                               prior_orientation=prior_orientation, backend=backend)

def backend_record(method: str, params: Optional[dict] = None) -> dict:
    """What runs for ``method`` ("ddcv" | "ddcv-ref") with these method parameters on this
    host, for run records: ``{"backend": the concrete backend, "isa": its instruction set,
    "dispatch": dispatch.selected_backend(variant=method).as_dict()}`` (the host's choice for
    that kernel family and how it was made). Raises ConfigError as the method itself would for
    a backend the host cannot run."""
    params = dict(params or {})
    backend = params.pop("backend", "numba")
    if method == "ddcv":
        keys = ("radius", "dilation", "sigma", "vc", "stable_scale", "jump_scale", "mild_px", "jump_px",
                "weights", "spatial_sigma", "gamma", "gamma_radius", "count_centre", "prior_orientation")
        ran = resolve_backend(paper_spec(**{k: v for k, v in params.items() if k in keys}), backend)
    elif method == "ddcv-ref":
        ran = resolve_ref_backend(backend, int(params.get("radius", 6)))
    else:
        raise ValueError(f"backend_record: {method!r} is not a DDCV method")
    choice = dispatch.selected_backend(variant=method).as_dict()
    if choice.get("cache"):  # records name the cache file, not this machine's folders
        choice["cache"] = Path(choice["cache"]).name
    return {"backend": ran, "isa": dispatch.isa_of(ran), "dispatch": choice}
