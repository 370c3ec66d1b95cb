"""Confidence methods and their registry (see :mod:`confbench.methods.base`)."""
from .base import METHODS, ConfidenceMethod, get_method, method_names, register_method

__all__ = ["METHODS", "ConfidenceMethod", "get_method", "method_names", "register_method"]
