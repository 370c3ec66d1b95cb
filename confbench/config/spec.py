"""Run configuration: what to evaluate (datasets x inputs x methods) and how.

A configuration comes from a TOML file (``confbench run --config FILE``) or
from command-line flags (:func:`config_from_args`, the only place flags are
parsed into a run); both produce a :class:`RunConfig`, and every flag given over
a file is listed in ``RunConfig.overrides``. Strings may use
``${VAR}`` / ``$VAR`` environment variables (e.g. ``${CONFBENCH_SHARED}``);
relative paths are resolved against the config file's folder.

TOML layout::

    out = "results/my-run"            # optional; --out overrides
    protocol = "default"              # a preset name, or a table of fields
    reldepth = {type = "tflite", model = "${CONFBENCH_SHARED}/models/pydnet++/optimized_pydnet++.tflite"}
    methods = ["ddcv", "ddcv-ref", "da", {name = "ddcv", label = "ddcv-s3", params = {sigma = 3}}]

    [[datasets]]
    name = "kitti2015"                # registered adapter
    label = "KITTI 2015"              # optional; shown in tables
    root = "${CONFBENCH_SHARED}/data/kitti2015"
    split = "training"                # optional
    frames = ["000046_10"]            # optional subset
    inputs = ["sgbm", "bm"]           # optional: which inputs (by name) apply; default all

    [[inputs]]
    name = "sgbm"                     # built-in matcher
    [[inputs]]
    name = "IGEV-Stereo"
    type = "files"
    root = "/preds/igev/kitti2015"
    datasets = ["KITTI 2015"]         # optional: restrict to these dataset labels

    [timing]
    warmup = 1                        # untimed calls per (process, method, frame size) first
    repeats = 1
    isolate = true                    # no method timed while another task computes (host-wide)

    [statistics]
    n_boot = 1000                     # bootstrap resamples for intervals and significance
"""
from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Union

from ..errors import ConfigError

_ENV = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}|\$([A-Za-z_][A-Za-z0-9_]*)")


def expand_env(value: str, where: str = "config") -> str:
    def sub(m):
        var = m.group(1) or m.group(2)
        if var not in os.environ:
            raise ConfigError(f"{where}: environment variable ${var} is not set (used in '{value}')")
        return os.environ[var]

    return _ENV.sub(sub, value)


@dataclass
class DatasetSpec:
    name: str
    root: Optional[str] = None
    label: Optional[str] = None
    split: Optional[str] = None
    frames: Optional[List[str]] = None
    limit: Optional[int] = None
    inputs: Optional[List[str]] = None
    skip_missing: bool = False
    options: Dict[str, Any] = field(default_factory=dict)

    @property
    def key(self) -> str:
        return self.label or self.name


@dataclass
class MethodSpec:
    """A method of a run: registered ``name``, table ``label``, parameter overrides, and for
    precomputed confidences the ``input`` network they belong to (``all_inputs``: every input)."""

    name: str
    label: Optional[str] = None
    params: Dict[str, Any] = field(default_factory=dict)
    input: Optional[str] = None
    all_inputs: bool = False

    @property
    def key(self) -> str:
        return self.label or self.name


@dataclass
class RunConfig:
    datasets: List[DatasetSpec]
    inputs: List[Dict[str, Any]]
    methods: List[MethodSpec]
    reldepth: Union[str, Dict[str, Any], None] = "auto"
    protocol: Union[str, Dict[str, Any]] = "default"
    out: Optional[str] = None
    cache_dir: Optional[str] = None
    warmup: int = 1
    repeats: int = 1
    #: time each method only while no other task computes (confbench.timing.TimingGate); False lets
    #: timed calls overlap other tasks (throughput; Table III then says its times are not isolated)
    isolate_timing: bool = True
    #: write every method's map per frame: {"dir", "fmt"} (confbench.run.confmaps), or None
    save_confidence: Optional[Dict[str, str]] = None
    save_maps: int = 1
    skip_missing: bool = False
    methods_auto: bool = False
    sanity_check: bool = True
    keep_going: bool = False
    #: bootstrap resamples of the statistics step (intervals, significance; statistics.json)
    n_boot: int = 1000
    #: what the results folder keeps per task (:mod:`confbench.results.store`; part of every key)
    store: str = "exact"
    #: score a model trained by ``confbench train`` on its own training frames (refused otherwise; said)
    allow_training_frames: bool = False
    #: leave the frames such a model was trained on out of the run (every method; said)
    skip_training_frames: bool = False
    #: what the command line replaced of a config file, in words (run.json "overrides")
    overrides: List[str] = field(default_factory=list)
    #: what was chosen for the user, in words (run.json "notes"; e.g. the default run's set)
    notes: List[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)

    def fingerprint(self) -> str:
        """Hash of everything that changes results (not out/cache/timing)."""
        d = self.to_dict()
        for k in ("out", "cache_dir", "warmup", "repeats", "isolate_timing", "save_confidence", "save_maps", "keep_going",
                  "overrides", "notes", "n_boot", "allow_training_frames", "skip_training_frames"):
            d.pop(k, None)
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


#: formats of ``save_confidence`` (confbench.run.confmaps writes them)
CONFIDENCE_FORMATS = ("pfm", "npy", "png16")


def parse_save_confidence(text: Optional[str]) -> Optional[dict]:
    """``DIR[:fmt=F]`` -> ``{"dir": absolute DIR, "fmt": F}`` (None for None / "")."""
    if not text:
        return None
    folder, _, opt = str(text).partition(":fmt=")
    fmt = opt or "pfm"
    if fmt not in CONFIDENCE_FORMATS:
        raise ConfigError(f"save_confidence {text}: fmt={fmt!r} is not one of {', '.join(CONFIDENCE_FORMATS)}")
    return {"dir": str(Path(folder).expanduser().resolve()), "fmt": fmt}


def _save_confidence(raw: dict, where: str):
    v = raw.get("save_confidence")
    if v is not None and not isinstance(v, str):
        raise ConfigError(f"{where}: save_confidence takes \"DIR[:fmt=pfm|npy|png16]\", got {v!r}")
    return parse_save_confidence(v)


def _method_spec(m, where) -> MethodSpec:
    if isinstance(m, str):
        return MethodSpec(name=m)
    if isinstance(m, dict) and "name" in m:
        extra = set(m) - {"name", "label", "params", "input", "all_inputs"}
        if extra:
            raise ConfigError(f"{where}: method entry '{m['name']}' has unknown keys {sorted(extra)} "
                              f"(known: name, label, params, input, all_inputs; parameters go in params = {{...}})")
        if not isinstance(m.get("params", {}), dict):
            raise ConfigError(f"{where}: method '{m['name']}': params must be a table, got {m['params']!r}")
        return MethodSpec(name=m["name"], label=m.get("label"), params=dict(m.get("params", {})),
                          input=m.get("input"), all_inputs=bool(m.get("all_inputs", False)))
    raise ConfigError(f"{where}: a method must be a name or a table with 'name', got {m!r}")


def _resolve_paths(obj, base: Path, where: str):
    """Expand env vars in every string and make 'root'/'model'/... paths absolute."""
    path_keys = {"root", "model", "right_root", "stack_root", "out", "cache_dir", "path"}
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            v = _resolve_paths(v, base, where)
            if k in path_keys and isinstance(v, str) and v and not os.path.isabs(v) and ("/" in v or v.startswith(".")):
                v = str((base / v).resolve())
            out[k] = v
        return out
    if isinstance(obj, list):
        return [_resolve_paths(v, base, where) for v in obj]
    if isinstance(obj, str):
        return expand_env(obj, where)
    return obj


def load_config(path) -> RunConfig:
    """Read a TOML run configuration; errors name the file and the key."""
    path = Path(path)
    from .._toml import tomllib

    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    where = str(path)
    known = {"out", "protocol", "reldepth", "methods", "datasets", "inputs", "timing", "cache_dir",
             "skip_missing", "save_maps", "description", "sanity_check", "keep_going", "statistics", "store",
             "save_confidence", "allow_training_frames", "skip_training_frames"}
    extra = set(raw) - known
    if extra:
        raise ConfigError(f"{where}: unknown top-level keys {sorted(extra)}; known: {sorted(known)}")
    raw = _resolve_paths(raw, path.parent, where)
    if "datasets" not in raw or not raw["datasets"]:
        raise ConfigError(f"{where}: no [[datasets]] given")
    datasets = []
    for i, d in enumerate(raw["datasets"]):
        if "name" not in d:
            raise ConfigError(f"{where}: datasets[{i}] has no 'name'")
        fields = {"name", "root", "label", "split", "frames", "limit", "inputs", "skip_missing"}
        opts = {k: v for k, v in d.items() if k not in fields}
        bad = sorted(set(opts) - {"layout"})
        if bad or ("layout" in opts and d["name"] != "folder"):
            raise ConfigError(f"{where}: datasets[{i}] ('{d.get('label') or d['name']}') has unknown key(s) "
                              f"{bad or ['layout']}; known: {sorted(fields)} (+ 'layout' for name = \"folder\")")
        datasets.append(DatasetSpec(**{k: v for k, v in d.items() if k in fields}, options=opts))
    asked = [n for d in datasets for n in (d.inputs or [])]
    inputs = raw.get("inputs", [{"name": n} for n in dict.fromkeys(asked)] or [{"name": "sgbm"}])
    for i, s in enumerate(inputs):
        if isinstance(s, str):
            inputs[i] = {"name": s}
        elif "name" not in s:
            raise ConfigError(f"{where}: inputs[{i}] has no 'name'")
    methods_raw = raw.get("methods", "auto")
    methods_auto = methods_raw == "auto"
    methods = [] if methods_auto else [_method_spec(m, where) for m in methods_raw]
    stats = raw.get("statistics", {})
    if not isinstance(stats, dict) or set(stats) - {"n_boot"}:
        raise ConfigError(f"{where}: [statistics] takes n_boot only (bootstrap resamples), got {stats!r}")
    store = raw.get("store", {})
    if not isinstance(store, dict) or set(store) - {"mode"}:
        raise ConfigError(f"{where}: [store] takes mode only (\"exact\" or \"pixels\"), got {store!r}")
    from ..results.store import DEFAULT_STORE, check_mode

    store_mode = check_mode(str(store.get("mode", DEFAULT_STORE)), f"{where}: [store] mode")
    timing = raw.get("timing", {})
    extra = sorted(set(timing) - {"warmup", "repeats", "isolate"}) if isinstance(timing, dict) else ["(not a table)"]
    if extra:
        raise ConfigError(f"{where}: unknown [timing] key(s) {extra}; known: ['isolate', 'repeats', 'warmup']")
    return RunConfig(datasets=datasets, inputs=inputs, methods=methods, methods_auto=methods_auto,
                     reldepth=raw.get("reldepth", "auto"), protocol=raw.get("protocol", "default"),
                     out=raw.get("out"), cache_dir=raw.get("cache_dir"),
                     warmup=int(timing.get("warmup", 1)), repeats=int(timing.get("repeats", 1)),
                     isolate_timing=_bool(timing.get("isolate", True), "[timing] isolate", where),
                     save_maps=int(raw.get("save_maps", 1)), save_confidence=_save_confidence(raw, where), skip_missing=bool(raw.get("skip_missing", False)),
                     sanity_check=_bool(raw.get("sanity_check", True), "sanity_check", where),
                     keep_going=_bool(raw.get("keep_going", False), "keep_going", where),
                     n_boot=int(stats.get("n_boot", 1000)), store=store_mode,
                     allow_training_frames=_bool(raw.get("allow_training_frames", False), "allow_training_frames", where),
                     skip_training_frames=_bool(raw.get("skip_training_frames", False), "skip_training_frames", where))


def _bool(v, key: str, where: str) -> bool:
    if not isinstance(v, bool):
        raise ConfigError(f"{where}: {key} must be true or false, got {v!r}")
    return v
