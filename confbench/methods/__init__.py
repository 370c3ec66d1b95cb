"""Confidence methods and their registry (see :mod:`confbench.methods.base`)."""
from .base import METHODS, ConfidenceMethod, MethodRecord, get_method, method_names, register_method

#: ``confbench.methods.get(name, **params)`` / ``.names()``: the API spellings
get = get_method
names = method_names

__all__ = ["METHODS", "ConfidenceMethod", "MethodRecord", "get", "get_method", "method_names", "names",
           "register_method"]
