"""DDCV variant *paper*: the public plain-array function and its backend routing.

Definition, units and conventions: :mod:`confbench.methods.ddcv` (package docstring).
Backends (``backend=``): "numba" (default) = the host's choice (:mod:`.dispatch`; options
outside the explicit-SIMD envelope, i.e. Gaussian weights or windows reaching beyond 8 px
(votes) / 16 px (gamma), run ``numba-auto``), "simd-avx512" / "simd-avx2" (explicit-SIMD
LLVM IR, :mod:`.irgen`; a ConfigError if the host cannot run them or the options are outside
their envelope), "numba-auto" (portable numba kernels), "numpy" (:mod:`.reference`). All
give bitwise-identical output.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from ...errors import ConfigError
from . import dispatch, reference, runtime
from .params import BACKENDS, PaperSpec, as_maps, check_choice, kernel_ready, paper_spec


def ddcv_confidence(disp, rel, *, radius: int = 5, dilation: int = 1, sigma: float = 2.0,
                    vc: str = "prose", stable_scale: float = 1.0, jump_scale: Optional[float] = None,
                    mild_px: Optional[float] = None, jump_px: float = 1.0,
                    weights: str = "uniform", spatial_sigma: float = 10.0,
                    gamma: Optional[float] = None, gamma_radius: Optional[int] = None,
                    count_centre: bool = False, prior_orientation: str = "closer",
                    backend: str = "numba", return_gamma: bool = False):
    """DDCV, variant *paper* (see the package docstring for the exact definition).

    disp: (H, W) disparity in pixels, NaN/inf = invalid. rel: (H, W) relative depth, larger =
    closer (``prior_orientation="farther"`` negates it). Any real dtype and memory layout.
    radius / dilation: window half-size in taps and tap spacing in pixels (5 / 1 → 11×11).
    sigma: the paper's σ (= 2). Stable pairs: ``|dR| <= gamma*stable_scale`` must have
    ``|dD| <= mild_px`` (default sigma); discontinuous pairs: ``|dR| >= gamma*jump_scale``
    (default sigma) must have ``|dD| >= jump_px`` (1 px). vc: "prose" | "as-printed".
    weights: "uniform" (paper) | "gaussian" (``exp(-(a²+b²)/spatial_sigma²)``, tap units).
    gamma: fix the global scale instead of estimating it; gamma_radius: estimate it over a
    dilation-1 window of this radius instead of the vote window. count_centre: add the centre
    as one positive vote. backend: see the module docstring. Returns float32 (H, W) in [0, 1]
    (and gamma if ``return_gamma``).
    """
    check_choice("backend", backend, BACKENDS)
    spec = paper_spec(radius=radius, dilation=dilation, sigma=sigma, vc=vc, stable_scale=stable_scale,
                      jump_scale=jump_scale, mild_px=mild_px, jump_px=jump_px, weights=weights,
                      spatial_sigma=spatial_sigma, gamma=gamma, gamma_radius=gamma_radius,
                      count_centre=count_centre, prior_orientation=prior_orientation)
    D, R = as_maps(disp, rel, "ddcv")
    H, W = D.shape
    if H == 0 or W == 0:
        out = np.zeros((H, W), np.float32)
        return (out, float("nan")) if return_gamma else out
    out, g = run_paper(D, R, spec, backend)
    return (out, g) if return_gamma else out


def resolve_backend(spec: PaperSpec, backend: str) -> str:
    """The concrete backend that ``backend`` means for these options on this host."""
    if backend == "numba":
        chosen = dispatch.selected_backend().backend
        if chosen in dispatch.SIMD_ISA and not runtime.simd_ok(spec):
            return "numba-auto"
        return chosen
    if backend in dispatch.SIMD_ISA:
        dispatch.check_runnable(backend)
        if not runtime.simd_ok(spec):
            raise ConfigError(f"ddcv: backend {backend!r} handles uniform weights, vote windows reaching "
                              f"<= 8 px and gamma windows reaching <= 16 px (got weights={spec.weights!r}, "
                              f"reach {spec.reach}, gamma reach {spec.gamma_reach}); use 'numba' or 'numba-auto'")
    return backend


def run_paper(D, R, spec: PaperSpec, backend: str = "numba"):
    """(conf, gamma) of the paper variant for validated maps on ``backend``."""
    backend = resolve_backend(spec, backend)
    if backend == "numpy":
        return reference.paper_confidence(D, R, spec)
    D, R = kernel_ready(D), kernel_ready(R)
    return dispatch.run_backend(backend, D, R, spec)
