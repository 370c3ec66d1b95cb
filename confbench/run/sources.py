"""Input sources and relative-depth providers of a run, built once per process from their specs."""
from __future__ import annotations

from typing import Any, Dict

from ..identity import stable_hash

_CACHES: Dict[str, Dict[str, Any]] = {"input": {}, "prior": {}}


def get_source(spec: Dict[str, Any]):
    """The input source of ``spec`` (built once per process)."""
    from ..inputs.base import make_input

    key = stable_hash(spec)
    if key not in _CACHES["input"]:
        _CACHES["input"][key] = make_input(spec)
    return _CACHES["input"][key]


def get_prior(spec):
    """The relative-depth provider of ``spec`` (built once per process)."""
    from ..reldepth import make_reldepth

    key = stable_hash(spec)
    if key not in _CACHES["prior"]:
        _CACHES["prior"][key] = make_reldepth(spec)
    return _CACHES["prior"][key]
