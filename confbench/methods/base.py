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
from typing import Any, Callable, Dict, FrozenSet, Iterable, Mapping, Optional

import numpy as np

from ..errors import ConfbenchError, InputError, MissingInputError
from ..frame import Inputs
from ..registry import Registry

#: families, used to group ``confbench methods``
FAMILIES = ("prior-guided", "learned-onnx", "hand-crafted", "cost-volume", "precomputed", "other")

#: modules of confbench.methods that register the built-in methods
BUILTIN_MODULES = ("ddcv", "handcrafted_methods", "cost_measures_methods", "pandora_measures", "onnx_models", "ccnn_official",
                   "precomputed", "psmnet_conf", "sednet", "trained")

METHODS = Registry("confidence method", entry_point_group="confbench.methods",
                   builtin_modules=[f"confbench.methods.{m}" for m in BUILTIN_MODULES])


@dataclass(frozen=True)
class MethodRecord:
    """The frozen description of a registered method: what the registry stores and run.json records.

    ``defaults``: every keyword parameter of ``func`` with its default (``None`` where the
    signature has none), overlaid with the parameters bound at registration (variants as data).
    ``optional_needs``: inputs the method uses when present (e.g. ``ddcv-ref``'s left-right step
    on ``right_disparity``); whether they were present is recorded per frame.
    ``validate(**params)`` (optional) raises :class:`~confbench.errors.ConfigError` for bad values
    before any work; ``files(frame, **params)`` (optional) names the files the method reads for a
    frame (``{name: path}``), so results are keyed on their content.
    ``module`` / ``distribution``: where the code lives and the installed package version.
    ``batch(inputs, methods)`` (optional): work several methods of one frame share (e.g. one pass
    over the cost volume); the runner calls it once with every configured method of the task that
    has the same hook, before running them, and charges its time equally to them (``shared_ms``).
    ``crash_isolated``: the runner calls the method in a child process (:mod:`confbench.isolation`),
    so a crash of its native code fails the method on that frame instead of ending the run; its
    times are the child's compute time (recorded as ``isolation`` in run.json).
    """

    name: str
    func: Callable[..., np.ndarray]
    family: str = "other"
    needs: FrozenSet[str] = frozenset({"disparity"})
    optional_needs: FrozenSet[str] = frozenset()
    higher_is_better: bool = True
    description: str = ""
    provenance: str = ""
    defaults: Mapping[str, Any] = field(default_factory=dict)
    info: Optional[Callable[..., dict]] = None
    validate: Optional[Callable[..., None]] = None
    files: Optional[Callable[..., Dict[str, Any]]] = None
    module: str = ""
    distribution: str = ""
    accepts_any_param: bool = False
    annotations: Mapping[str, str] = field(default_factory=dict)
    #: run by ``methods = "auto"`` (False for slow variants a user asks for by name)
    auto: bool = True
    batch: Optional[Callable[..., None]] = None
    crash_isolated: bool = False

    def resolve(self, overrides: Mapping[str, Any]) -> Dict[str, Any]:
        """All parameters (defaults + ``overrides``) after checking names and types against the
        signature; unknown names and wrong types are a :class:`ConfigError` naming the method."""
        from ..errors import ConfigError

        unknown = sorted(set(overrides) - set(self.defaults)) if not self.accepts_any_param else []
        if unknown:
            import difflib

            hints = [f"'{u}' (did you mean '{m[0]}'?)" if (m := difflib.get_close_matches(u, self.defaults, 1))
                     else f"'{u}'" for u in unknown]
            raise ConfigError(f"method '{self.name}' has no parameter {', '.join(hints)}; "
                              f"it accepts {sorted(self.defaults) or 'none'}")
        for k, v in overrides.items():
            d = self.defaults.get(k)
            ann = self.annotations.get(k, "")
            if ann not in ("int", "float", "str", "bool"):
                continue  # undeclared, a union or another type: the method validates it
            if ann == "float" and d is not None and not isinstance(d, bool):
                d = float(d)
            bad = None
            if isinstance(d, bool):
                bad = not isinstance(v, (bool, np.bool_))
            elif isinstance(d, int):
                bad = isinstance(v, bool) or not isinstance(v, (int, np.integer))
            elif isinstance(d, float):
                bad = isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating))
            elif isinstance(d, str):
                bad = not isinstance(v, str)
            if bad:
                raise ConfigError(f"method '{self.name}': parameter {k} expects {type(d).__name__} "
                                  f"(default {d!r}), got {v!r} ({type(v).__name__})")
        p = dict(self.defaults)
        p.update(overrides)
        if self.validate is not None:
            sig = inspect.signature(self.validate).parameters
            kw = p if any(x.kind == x.VAR_KEYWORD for x in sig.values()) else {k: v for k, v in p.items() if k in sig}
            self.validate(**kw)
        return p

    def summary(self) -> dict:
        """JSON-able record (no callables) for run.json and ``confbench methods``."""
        d = {"name": self.name, "family": self.family, "needs": sorted(self.needs),
             "optional_needs": sorted(self.optional_needs), "higher_is_better": self.higher_is_better,
             "defaults": dict(self.defaults), "description": self.description,
             "provenance": self.provenance, "module": self.module, "distribution": self.distribution}
        if self.crash_isolated:  # only then: the records of every other method stay as they were
            from ..isolation import TIMING_NOTE

            d["isolation"] = TIMING_NOTE
        return d


@dataclass
class ConfidenceMethod:
    """A configured confidence method: a :class:`MethodRecord` plus its resolved parameters."""

    record: MethodRecord
    params: Dict[str, Any] = field(default_factory=dict)
    overrides: Dict[str, Any] = field(default_factory=dict)

    name = property(lambda self: self.record.name)
    func = property(lambda self: self.record.func)
    family = property(lambda self: self.record.family)
    needs = property(lambda self: self.record.needs)
    optional_needs = property(lambda self: self.record.optional_needs)
    higher_is_better = property(lambda self: self.record.higher_is_better)
    description = property(lambda self: self.record.description)
    provenance = property(lambda self: self.record.provenance)

    def check_inputs(self, inputs: Inputs) -> None:
        missing = sorted(set(self.needs) - inputs.available())
        if not missing:
            return
        if inputs.dataset or inputs.frame_id:
            raise MissingInputError(self.name, missing[0], f"not provided for {inputs.dataset}/{inputs.frame_id} "
                                                           f"(input '{inputs.input_name}')")
        given = ", ".join(f"{n}=..." for n in ["disparity", *missing] if ":" not in n)
        raise MissingInputError(self.name, missing[0], f"not in the Inputs given (a method called directly gets only "
                                                       f"what they hold: confbench.Inputs({given}); needs: "
                                                       f"{', '.join(sorted(self.needs))})")

    def __call__(self, inputs: Inputs) -> np.ndarray:
        """The confidence map (float32, the input's shape); ``inputs`` is an :class:`Inputs` or, for
        a method that needs only the disparity, the disparity map itself (float px, NaN invalid)."""
        if isinstance(inputs, np.ndarray):
            inputs = Inputs(disparity=np.asarray(inputs, np.float32))
        self.check_inputs(inputs)
        conf = self.func(inputs, **self.params)
        conf = np.asarray(conf)
        if conf.shape != inputs.shape:
            raise InputError(f"method '{self.name}' returned shape {conf.shape}, "
                             f"expected {inputs.shape}")
        return conf.astype(np.float32, copy=False)

    def __reduce__(self):
        # to a worker process: by its record, whose functions must be importable; a built-in
        # method whose runner is a closure (the ONNX baselines) by name instead: the worker's
        # registry builds the same record when it imports the built-in module
        rec = self.record
        if rec.module in METHODS.builtin_modules and METHODS.get(rec.name) is rec:
            import pickle

            try:
                pickle.dumps(rec)
            except Exception:
                rec = None
        return (_rebuild_method, (self.record.name, dict(self.overrides), rec))

    def files(self, frame) -> Dict[str, Any]:
        """The files this method reads for ``frame`` (``{}`` for methods that read none)."""
        if self.record.files is None:
            return {}
        return dict(self.record.files(frame, **self.params) or {})

    def describe(self) -> dict:
        """The full record: every resolved parameter (defaults included), which were overridden,
        provenance, module and distribution version, plus the info hook's extras (weights sha256)."""
        d = self.record.summary()
        d.pop("defaults")
        d["params"] = dict(self.params)
        d["overrides"] = dict(self.overrides)
        if self.record.info is not None:
            try:
                # an info hook receives the method's params it names (or all of them with **kwargs),
                # e.g. a user's own model path
                sig = inspect.signature(self.record.info).parameters
                if any(x.kind == x.VAR_KEYWORD for x in sig.values()):
                    d.update(self.record.info(**self.params))
                else:
                    d.update(self.record.info(**{k: v for k, v in self.params.items() if k in sig}))
            except ConfbenchError as exc:
                d["info_error"] = str(exc)
        return d


def _rebuild_method(name: str, overrides: Dict[str, Any], record: Optional["MethodRecord"]) -> "ConfidenceMethod":
    if record is None:
        return get_method(name, **overrides)
    return ConfidenceMethod(record=record, params=record.resolve(overrides), overrides=overrides)


def _distribution_of(module: str) -> str:
    top = module.split(".")[0]
    if top == "confbench":
        from .. import __version__

        return f"confbench {__version__}"
    try:
        from importlib.metadata import packages_distributions, version

        dists = packages_distributions().get(top) or [top]
        return f"{dists[0]} {version(dists[0])}"
    except Exception:  # not an installed distribution (a script, a test module)
        return ""


def register_method(name: str, *, family: str = "other", needs: Iterable[str] = ("disparity",),
                    optional_needs: Iterable[str] = (), higher_is_better: bool = True,
                    description: str = "", provenance: str = "",
                    defaults: Optional[Dict[str, Any]] = None, info: Optional[Callable[[], dict]] = None,
                    validate: Optional[Callable[..., None]] = None,
                    files: Optional[Callable[..., Dict[str, Any]]] = None, auto: bool = True,
                    batch: Optional[Callable[..., None]] = None, crash_isolated: bool = False):
    """Decorator registering ``func(inputs, **params) -> conf`` as method ``name``.

    ``defaults`` are parameters bound at registration (so one function can be
    registered twice as two named variants). ``description`` defaults to the
    function's docstring's first line. ``validate`` / ``files``: see :class:`MethodRecord`;
    ``auto=False`` leaves the method out of ``methods = "auto"`` (asked for by name only);
    ``batch``: shared work of several methods of a frame (see :class:`MethodRecord`);
    ``crash_isolated=True``: run in a child process whose death fails the method on that frame
    (:mod:`confbench.isolation`).
    """
    needs = frozenset(needs)
    optional_needs = frozenset(optional_needs)
    bad = {n for n in needs | optional_needs if not Inputs.is_known_need(n)}
    if bad:
        raise ConfbenchError(f"method '{name}': unknown needs {sorted(bad)}; known {Inputs.KNOWN_NEEDS} "
                             f"and '{Inputs.AUX_PREFIX}<name>'")
    if family not in FAMILIES:
        raise ConfbenchError(f"method '{name}': unknown family '{family}'; known {FAMILIES}")

    def deco(func):
        doc = description or (inspect.getdoc(func) or "").split("\n")[0]
        sig = list(inspect.signature(func).parameters.values())[1:]
        accepts_kw = any(x.kind == x.VAR_KEYWORD for x in sig)
        params = {x.name: (None if x.default is inspect.Parameter.empty else x.default)
                  for x in sig if x.kind in (x.POSITIONAL_OR_KEYWORD, x.KEYWORD_ONLY)}
        bound = dict(defaults or {})
        unknown = sorted(set(bound) - set(params)) if not accepts_kw else []
        if unknown:
            raise ConfbenchError(f"method '{name}': registered defaults {unknown} are not parameters of "
                                 f"{func.__qualname__}")
        params.update(bound)
        ann = {x.name: (x.annotation if isinstance(x.annotation, str) else getattr(x.annotation, "__name__", str(x.annotation)))
               for x in sig if x.annotation is not inspect.Parameter.empty}
        module = getattr(func, "__module__", "") or ""
        rec = MethodRecord(name=name, func=func, family=family, needs=needs, optional_needs=optional_needs,
                           higher_is_better=higher_is_better, description=doc, provenance=provenance,
                           defaults=params, info=info, validate=validate, files=files, module=module,
                           distribution=_distribution_of(module), accepts_any_param=accepts_kw,
                           annotations=ann, auto=auto, batch=batch, crash_isolated=bool(crash_isolated))
        METHODS.register(name, rec, family=family)
        return func

    return deco


def get_method(name: str, **params) -> ConfidenceMethod:
    """Build the method ``name`` with ``params`` overriding its registered defaults (names, types
    and values checked: :class:`~confbench.errors.ConfigError` on a typo or a bad value)."""
    rec = METHODS.get(name)
    return ConfidenceMethod(record=rec, params=rec.resolve(params), overrides=dict(params))


def method_names() -> list:
    return METHODS.names()
