"""A small generic registry: one per kind of thing (methods, datasets, inputs, ...).

Usage::

    METHODS = Registry("confidence method", entry_point_group="confbench.methods")

    @METHODS.register("my-method", family="hand-crafted")
    class MyMethod(...): ...

``get`` raises :class:`~confbench.errors.UnknownNameError` with close-match
suggestions. Third-party packages add entries through the entry-point group;
they are loaded lazily the first time the registry is queried.
"""
from __future__ import annotations

from typing import Any, Callable, Dict, Iterator, List, Optional, Sequence

from .errors import ConfbenchError, UnknownNameError


class Registry:
    def __init__(self, kind: str, entry_point_group: Optional[str] = None, builtin_modules: Sequence[str] = ()):
        self.kind = kind
        #: modules that register the built-in entries when imported (loaded on first query)
        self.builtin_modules = tuple(builtin_modules)
        self._builtins_loaded = not self.builtin_modules
        self.entry_point_group = entry_point_group
        self._items: Dict[str, Any] = {}
        self._meta: Dict[str, dict] = {}
        self._plugins_loaded = entry_point_group is None
        self.plugin_errors: Dict[str, str] = {}
        #: ``resolver(name) -> bool`` called for a name not registered: it may register it (e.g. a
        #: model the user trained, ``ccnn@NAME``) and return True, or raise its own one-line error
        self.resolvers: List[Callable[[str], bool]] = []

    def register(self, name: str, obj: Any = None, *, overwrite: bool = False, **meta) -> Callable:
        """Register ``obj`` under ``name``; usable as ``@reg.register("name", **meta)``."""

        def deco(o):
            if name in self._items and not overwrite and self._items[name] is not o:
                raise ConfbenchError(f"{self.kind} '{name}' is already registered")
            self._items[name] = o
            self._meta[name] = dict(meta)
            return o

        return deco(obj) if obj is not None else deco

    def load(self) -> None:
        """Import the built-in modules, then the entry-point plugins (once; idempotent)."""
        self._load_plugins()

    def _load_plugins(self) -> None:
        if not self._builtins_loaded:
            self._builtins_loaded = True
            import importlib

            for mod in self.builtin_modules:
                try:
                    importlib.import_module(mod)
                except ModuleNotFoundError as exc:
                    if exc.name != mod:  # a missing dependency of a built-in module is a real error
                        raise
        if self._plugins_loaded:
            return
        self._plugins_loaded = True
        from importlib.metadata import entry_points

        for ep in entry_points(group=self.entry_point_group):
            try:
                ep.load()  # importing the module registers its entries
            except Exception as exc:  # a broken plugin must not break confbench
                self.plugin_errors[ep.name] = f"{type(exc).__name__}: {exc}"

    def get(self, name: str) -> Any:
        self._load_plugins()
        if name not in self._items:
            for resolve in self.resolvers:
                if resolve(name) and name in self._items:
                    break
        try:
            return self._items[name]
        except KeyError:
            err = UnknownNameError(self.kind, name, self._items)
            if self.plugin_errors:
                # a plugin that failed to import may be the one that would have registered `name`
                broken = "; ".join(f"'{k}': {v}" for k, v in sorted(self.plugin_errors.items()))
                err.args = (f"{err.args[0]}; plugin(s) of entry-point group '{self.entry_point_group}' "
                            f"failed to import: {broken}",)
            raise err from None

    def build(self, kind: str, spec: dict, label: str) -> Any:
        """The one spec -> object path of every registry: call entry ``kind`` with the spec's
        parameters, given flat or under ``params`` (not both for one name); ``label`` names the
        thing in errors. A factory's TypeError (unknown or missing parameter) is a ConfigError."""
        from .errors import ConfigError

        spec = dict(spec)
        params = dict(spec.pop("params", None) or {})
        overlap = set(params) & set(spec)
        if overlap:
            raise ConfigError(f"{self.kind} '{label}': parameter(s) {sorted(overlap)} given twice")
        params.update(spec)
        factory = self.get(kind)
        try:
            return factory(**params)
        except TypeError as exc:
            raise ConfigError(f"{self.kind} '{label}': bad parameters {sorted(params)}: {exc}") from None

    def meta(self, name: str) -> dict:
        self.get(name)
        return self._meta[name]

    def names(self) -> list:
        self._load_plugins()
        return sorted(self._items)

    def __contains__(self, name: str) -> bool:
        self._load_plugins()
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())
