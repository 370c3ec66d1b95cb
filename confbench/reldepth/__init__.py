"""Relative-depth priors (larger = closer, affine-invariant) for DDCV and friends.

See :mod:`confbench.reldepth.base` for the provider interface and specs,
:mod:`confbench.models` for the model registry / local cache.
"""
from .base import RELDEPTH, RelDepthProvider, make_reldepth, provider_types
from ..models.registry import fetch_model, list_models, resolve_model
from .auto import best_offline_provider

__all__ = ["RELDEPTH", "RelDepthProvider", "make_reldepth", "provider_types",
           "best_offline_provider", "fetch_model", "list_models", "resolve_model"]
