"""Confidence methods: the base class, the registry and the ``register_method`` decorator.

A method turns :class:`~confbench.frame.Inputs` into a float32 (H, W)
confidence map. ``higher_is_better`` says whether a larger output means
*more* confident (True for most; False for uncertainty-like outputs, which
the runner negates before ranking). Non-finite outputs are ranked as the
least confident pixels.

Adding a method::

    from confbench.methods import register_method

    @register_method("my-da", family="hand-crafted", needs={"disparity"})
    def my_da(inputs, radius: int = 5):
        ...
        return conf  # float32 (H, W), higher = more confident
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, FrozenSet, Iterable, Optional

import numpy as np

from ..errors import ConfbenchError, InputError, MissingInputError
from ..frame import Inputs
from ..registry import Registry

#: families, used to group ``confbench methods``
FAMILIES = ("prior-guided", "learned-onnx", "hand-crafted", "precomputed", "other")

METHODS = Registry("confidence method", entry_point_group="confbench.methods",
                   builtin_loader=lambda: _ensure_builtin_methods())


@dataclass
class ConfidenceMethod:
    """A configured confidence method (a registered factory plus parameters)."""

    name: str
    func: Callable[..., np.ndarray]
    family: str = "other"
    needs: FrozenSet[str] = frozenset({"disparity"})
    higher_is_better: bool = True
    description: str = ""
    provenance: str = ""
    params: Dict[str, Any] = field(default_factory=dict)
    #: optional hook returning extra provenance (e.g. weights path/sha) for run.json
    info: Optional[Callable[[], dict]] = None

    def check_inputs(self, inputs: Inputs) -> None:
        missing = sorted(set(self.needs) - inputs.available())
        if missing:
            raise MissingInputError(self.name, missing[0],
                                    f"not provided for {inputs.dataset}/{inputs.frame_id} "
                                    f"(input '{inputs.input_name}')")

    def __call__(self, inputs: Inputs) -> np.ndarray:
        self.check_inputs(inputs)
        conf = self.func(inputs, **self.params)
        conf = np.asarray(conf)
        if conf.shape != inputs.shape:
            raise InputError(f"method '{self.name}' returned shape {conf.shape}, "
                             f"expected {inputs.shape}")
        return conf.astype(np.float32, copy=False)

    def describe(self) -> dict:
        d = {"name": self.name, "family": self.family, "needs": sorted(self.needs),
             "higher_is_better": self.higher_is_better, "params": dict(self.params),
             "description": self.description, "provenance": self.provenance}
        if self.info is not None:
            try:
                # an info hook receives the method's params it names (or all of them with **kwargs),
                # e.g. a user's own model path
                sig = inspect.signature(self.info).parameters
                if any(x.kind == x.VAR_KEYWORD for x in sig.values()):
                    d.update(self.info(**self.params))
                else:
                    d.update(self.info(**{k: v for k, v in self.params.items() if k in sig}))
            except ConfbenchError as exc:
                d["info_error"] = str(exc)
        return d


def register_method(name: str, *, family: str = "other", needs: Iterable[str] = ("disparity",),
                    higher_is_better: bool = True, description: str = "", provenance: str = "",
                    defaults: Optional[Dict[str, Any]] = None, info: Optional[Callable[[], dict]] = None):
    """Decorator registering ``func(inputs, **params) -> conf`` as method ``name``.

    ``defaults`` are parameters bound at registration (so one function can be
    registered twice as two named variants). ``description`` defaults to the
    function's docstring's first line.
    """
    needs = frozenset(needs)
    bad = {n for n in needs if not Inputs.is_known_need(n)}
    if bad:
        raise ConfbenchError(f"method '{name}': unknown needs {sorted(bad)}; known {Inputs.KNOWN_NEEDS} "
                             f"and '{Inputs.AUX_PREFIX}<name>'")
    if family not in FAMILIES:
        raise ConfbenchError(f"method '{name}': unknown family '{family}'; known {FAMILIES}")

    def deco(func):
        doc = description or (inspect.getdoc(func) or "").split("\n")[0]
        spec = dict(func=func, family=family, needs=needs, higher_is_better=higher_is_better,
                    description=doc, provenance=provenance, defaults=dict(defaults or {}), info=info)
        METHODS.register(name, spec, family=family)
        return func

    return deco


def get_method(name: str, **params) -> ConfidenceMethod:
    """Build the method ``name`` with ``params`` overriding its registered defaults."""
    _ensure_builtin_methods()
    spec = METHODS.get(name)
    p = dict(spec["defaults"])
    p.update(params)
    sig = inspect.signature(spec["func"])
    accepts_kw = any(x.kind == x.VAR_KEYWORD for x in sig.parameters.values())
    if not accepts_kw:
        unknown = sorted(set(p) - set(list(sig.parameters)[1:]))
        if unknown:
            raise ConfbenchError(f"method '{name}' has no parameter(s) {unknown}; "
                                 f"it accepts {list(sig.parameters)[1:]}")
    return ConfidenceMethod(name=name, func=spec["func"], family=spec["family"], needs=spec["needs"],
                            higher_is_better=spec["higher_is_better"], description=spec["description"],
                            provenance=spec["provenance"], params=p, info=spec["info"])


def method_names() -> list:
    _ensure_builtin_methods()
    return METHODS.names()


_BUILTINS_LOADED = False


def _ensure_builtin_methods() -> None:
    """Import the built-in method modules (each registers itself)."""
    global _BUILTINS_LOADED
    if _BUILTINS_LOADED:
        return
    _BUILTINS_LOADED = True
    import importlib

    for mod in ("ddcv", "handcrafted", "onnx_models", "precomputed", "sednet"):
        try:
            importlib.import_module(f"confbench.methods.{mod}")
        except ModuleNotFoundError as exc:
            if exc.name != f"confbench.methods.{mod}":
                raise
