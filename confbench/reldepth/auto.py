"""``reldepth = "auto"``: the best relative-depth provider usable offline, and why."""
from __future__ import annotations

import os

from ..errors import ConfigError
from ..models.registry import MODEL_TYPES_BY_SUFFIX, _find_local, _registry, registry_names, resolve_model, where_found

#: preference order of best_offline_provider (better models first)
_PREFERENCE = ("depth-anything-v2-small", "pydnet++-onnx", "pydnet++")


def _runtime_available(kind: str) -> bool:
    import importlib.util

    mod = {"onnx": "onnxruntime", "tflite": "ai_edge_litert"}.get(kind)
    return mod is not None and importlib.util.find_spec(mod) is not None


def best_offline_provider() -> dict:
    """The spec of the best relative-depth provider usable offline.

    1. ``$CONFBENCH_RELDEPTH_MODEL`` (a registry name or a model path): used
       if set; a value that does not resolve raises :class:`ConfigError`
       (an explicit setting never falls back silently);
    2. else the first registry entry (Depth Anything V2 Small, then
       PyDNet++ as ONNX, then PyDNet++ as TFLite) present in the model cache
       (or bundled in ``confbench/models/``) whose runtime is installed;
    3. else ``{"type": "simulated"}`` — a prior derived from ground truth.

    The dict carries a ``why`` key explaining the choice (ignored by
    :func:`make_reldepth`); the caller should print it.
    """
    env = os.environ.get("CONFBENCH_RELDEPTH_MODEL")
    if env:
        path = resolve_model(env)
        if env in _registry():
            kind = _registry()[env]["type"]
        else:
            kind = MODEL_TYPES_BY_SUFFIX.get(path.suffix.lower())
            if kind is None:
                raise ConfigError(f"CONFBENCH_RELDEPTH_MODEL={env}: cannot tell the model type from the suffix "
                                  f"'{path.suffix}' (expected {', '.join(MODEL_TYPES_BY_SUFFIX)})")
        return {"type": kind, "model": env, "why": f"CONFBENCH_RELDEPTH_MODEL={env} ({path})"}
    names = [n for n in _PREFERENCE if n in _registry()] + [n for n in registry_names() if n not in _PREFERENCE]
    for name in names:
        e = _registry()[name]
        found = _find_local(e)
        if found is not None and _runtime_available(e["type"]):
            return {"type": e["type"], "model": name,
                    "why": f"real monocular network '{name}' ({e['type']}, {found.name}) found {where_found(found)}"}
    return {"type": "simulated",
            "why": f"no relative-depth model found offline (looked in the model cache: $CONFBENCH_MODELS, else "
                   f"$CONFBENCH_CACHE/models or ~/.cache/confbench/models; create PyDNet++ with `confbench models "
                   f"convert pydnet++ --tflite FILE`); using a prior SIMULATED from ground truth"}
