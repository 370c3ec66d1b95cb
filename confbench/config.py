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
    warmup = 1
    repeats = 1
"""
from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple, Union

from .errors import ConfigError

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
    save_maps: int = 1
    skip_missing: bool = False
    methods_auto: bool = False
    sanity_check: bool = True
    keep_going: bool = False
    #: what the command line replaced of a config file, in words (run.json "overrides")
    overrides: List[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)

    def fingerprint(self) -> str:
        """Hash of everything that changes results (not out/cache/timing)."""
        d = self.to_dict()
        for k in ("out", "cache_dir", "warmup", "repeats", "save_maps", "keep_going", "overrides"):
            d.pop(k, None)
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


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
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    where = str(path)
    known = {"out", "protocol", "reldepth", "methods", "datasets", "inputs", "timing", "cache_dir",
             "skip_missing", "save_maps", "description", "sanity_check", "keep_going"}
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
    timing = raw.get("timing", {})
    extra = sorted(set(timing) - {"warmup", "repeats"}) if isinstance(timing, dict) else ["(not a table)"]
    if extra:
        raise ConfigError(f"{where}: unknown [timing] key(s) {extra}; known: ['repeats', 'warmup']")
    return RunConfig(datasets=datasets, inputs=inputs, methods=methods, methods_auto=methods_auto,
                     reldepth=raw.get("reldepth", "auto"), protocol=raw.get("protocol", "default"),
                     out=raw.get("out"), cache_dir=raw.get("cache_dir"),
                     warmup=int(timing.get("warmup", 1)), repeats=int(timing.get("repeats", 1)),
                     save_maps=int(raw.get("save_maps", 1)), skip_missing=bool(raw.get("skip_missing", False)),
                     sanity_check=_bool(raw.get("sanity_check", True), "sanity_check", where),
                     keep_going=_bool(raw.get("keep_going", False), "keep_going", where))


def _bool(v, key: str, where: str) -> bool:
    if not isinstance(v, bool):
        raise ConfigError(f"{where}: {key} must be true or false, got {v!r}")
    return v


# ----------------------------------------------------------------------------- command-line flags
#
# The flags of ``confbench run`` become the same RunConfig a TOML file gives, here and only here.
# Over ``--config`` a flag either replaces the file's value — and says so in ``cfg.overrides``
# (console, run.json, table footers) — or is refused when the file must say it (what to run).

#: flags that select what to run: they belong in the config file, never over it
_REFUSED_OVER_CONFIG = (("--dataset", "dataset"), ("--root", "root"), ("--inputs", "inputs"), ("--pred", "pred"),
                        ("--pred-right", "pred_right"), ("--pred-format", "pred_format"),
                        ("--pred-scale", "pred_scale"), ("--pred-invalid", "pred_invalid"), ("--negate", "negate"),
                        ("--methods", "methods"))
_PROTOCOL_FLAGS = (("--pooling", "pooling"), ("--ties", "ties"), ("--mask", "mask"), ("--max-disp", "max_disp"),
                   ("--holes", "holes"), ("--density-steps", "density_steps"))
_PRED_OPTS = {"fmt": str, "scale": float, "invalid": float, "negate": bool, "pattern": str}


def split_csv(s: Optional[str]) -> List[str]:
    """``"a, b,,c"`` -> ``["a", "b", "c"]`` (None or "" -> [])."""
    return [x.strip() for x in s.split(",") if x.strip()] if s else []


def _parse_value(v: str):
    try:
        return json.loads(v)
    except ValueError:
        return v


def reldepth_spec(text: str, orientation: Optional[str]):
    """``--reldepth TEXT`` (+ ``--reldepth-orientation``) -> a relative-depth spec."""
    if text in ("auto", "simulated", "none") or text.startswith("simulated:"):
        if orientation:
            raise ConfigError(f"--reldepth-orientation applies to files:/onnx:/tflite: priors, not --reldepth {text}")
    if text in ("auto", "simulated", "none"):
        return text
    if ":" in text:
        kind, path = text.split(":", 1)
        if kind in ("files", "onnx", "tflite"):
            key = "root" if kind == "files" else "model"
            spec = {"type": kind, key: str(Path(path).expanduser().resolve()) if kind == "files" or Path(path).exists() else path}
            if orientation:
                spec["orientation"] = orientation
            return spec
        if kind == "simulated":
            return {"type": "simulated", "strength": float(path)}
    return {"type": "model", "model": text}


def protocol_from_args(args, base):
    """The protocol flags over ``base`` (a preset name or a table of fields)."""
    over = {k: getattr(args, k) for _, k in _PROTOCOL_FLAGS if getattr(args, k, None) is not None}
    if getattr(args, "metric", None):
        from .metrics.protocol import parse_metrics

        over.update(parse_metrics(args.metric))
    name = getattr(args, "protocol", None) or (base if isinstance(base, str) else None)
    if isinstance(base, dict) and not getattr(args, "protocol", None):
        return {**base, **over}
    if over:
        return {"base": name or "default", **over}
    return name or "default"


def parse_pred(text: str, args=None) -> dict:
    """``NAME=DIR[:fmt=F][:scale=S][:invalid=V][:negate][:pattern=P]`` -> a ``files`` input spec.
    Options not given per prediction come from --pred-format / --pred-scale / --pred-invalid / --negate."""
    if "=" not in text:
        raise ConfigError(f"--pred expects NAME=DIR[:fmt=...][:scale=...][:negate], got '{text}'")
    name, rest = text.split("=", 1)
    parts = rest.split(":")
    folder, opts = parts[0], {}  # a folder may contain ':' only where it is not followed by a known option
    for part in parts[1:]:
        key, has_value, val = part.partition("=")
        if key not in _PRED_OPTS or (key != "negate" and not has_value):
            if not opts:
                folder += ":" + part
                continue
            raise ConfigError(f"--pred {name}: unknown option '{part}' (known: {', '.join(_PRED_OPTS)})")
        if key == "negate":
            opts["negate"] = val.lower() not in ("0", "false", "no") if val else True
            continue
        try:
            opts[key] = _PRED_OPTS[key](val)
        except ValueError:
            raise ConfigError(f"--pred {name}: {key}={val!r} is not a {_PRED_OPTS[key].__name__}") from None
    spec = {"name": name, "type": "files", "root": str(Path(folder).expanduser().resolve())}
    if args is not None:
        for key, attr in (("fmt", "pred_format"), ("scale", "pred_scale"), ("invalid", "pred_invalid")):
            if getattr(args, attr, None) is not None:
                spec[key] = getattr(args, attr)
        if getattr(args, "negate", False):
            spec["negate"] = True
    spec.update(opts)
    return spec


def _method_params(args) -> Dict[str, dict]:
    params: Dict[str, dict] = {}
    for item in getattr(args, "param", None) or []:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise ConfigError(f"--param expects METHOD.KEY=VALUE, got '{item}'")
        k, v = item.split("=", 1)
        m, key = k.split(".", 1)
        params.setdefault(m, {})[key] = _parse_value(v)
    return params


def _apply_bindings(methods: List[MethodSpec], args) -> List[str]:
    """``--bind METHOD=INPUT`` / ``METHOD=*``; returns what each binding set."""
    binds = {}
    for item in getattr(args, "bind", None) or []:
        if "=" not in item:
            raise ConfigError(f"--bind expects METHOD=INPUT (or METHOD=*), got '{item}'")
        m, inp = item.split("=", 1)
        binds[m.strip()] = inp.strip()
    known = {m.key for m in methods} | {m.name for m in methods}
    unknown = sorted(set(binds) - known)
    if unknown:
        raise ConfigError(f"--bind names methods not in this run: {unknown}")
    said = []
    for m in methods:
        b = binds.get(m.key, binds.get(m.name))
        if b is None:
            continue
        before = "every input" if m.all_inputs else (m.input or "the input of its name")
        if b == "*":
            m.all_inputs = True
        else:
            m.input = b
        said.append(f"--bind {m.key}={b} overrides the config's binding ({before})")
    return said


def _over_datasets(cfg: RunConfig, args) -> List[str]:
    said = []
    for flag, attr in (("--split", "split"), ("--frames", "frames"), ("--limit", "limit")):
        v = getattr(args, attr, None)
        if v is not None:
            for d in cfg.datasets:
                setattr(d, attr, split_csv(v) if attr == "frames" else v)
            said.append(f"{flag} {v} overrides the config for every dataset")
    if getattr(args, "skip_missing", False) and not all(d.skip_missing for d in cfg.datasets):
        for d in cfg.datasets:
            d.skip_missing = True
        said.append("--skip-missing overrides the config: incomplete frames are skipped for every dataset")
    return said


def _over_reldepth(cfg: RunConfig, args) -> List[str]:
    orient = getattr(args, "reldepth_orientation", None)
    if getattr(args, "reldepth", None) is not None:
        before = cfg.reldepth
        cfg.reldepth = reldepth_spec(args.reldepth, orient)
        return [f"--reldepth {args.reldepth} overrides the config's prior ({_short(before)})"]
    if not orient:
        return []
    if not isinstance(cfg.reldepth, dict):
        raise ConfigError("--reldepth-orientation applies to a files:/onnx:/tflite: prior; the config's "
                          f"prior is {cfg.reldepth!r}")
    before = cfg.reldepth.get("orientation", "closer")
    cfg.reldepth = {**cfg.reldepth, "orientation": orient}
    return [f"--reldepth-orientation {orient} overrides the config ({before})"]


def _over_params(cfg: RunConfig, params: Dict[str, dict], where: str) -> List[str]:
    if not params:
        return []
    if cfg.methods_auto:
        raise ConfigError("--param needs the config to list its methods (it has methods = \"auto\")")
    by: Dict[str, MethodSpec] = {}
    for m in cfg.methods:
        by.setdefault(m.key, m)
        by.setdefault(m.name, m)
    unknown = sorted(set(params) - set(by))
    if unknown:
        raise ConfigError(f"--param names methods not in {where}: {unknown}")
    said = []
    for k, p in params.items():
        by[k].params.update(p)
        said.append(f"--param {k}.{', '.join(p)} overrides the config")
    return said


def _short(v) -> str:
    return v if isinstance(v, str) else json.dumps(v, sort_keys=True, default=str)


def _config_over_file(args, params) -> Tuple[RunConfig, List[str]]:
    """``--config FILE`` and the flags allowed over it (each one said)."""
    cfg = load_config(args.config)
    refused = [flag for flag, attr in _REFUSED_OVER_CONFIG if getattr(args, attr, None)]
    if refused:
        raise ConfigError(f"{', '.join(refused)} cannot be combined with --config (the config file says "
                          f"which datasets, inputs and methods to run): edit {args.config} instead")
    said = _over_datasets(cfg, args) + _over_reldepth(cfg, args) + _over_params(cfg, params, args.config)
    return cfg, said + _apply_bindings(cfg.methods, args)


def _inputs_from_flags(args) -> List[dict]:
    if args.inputs is not None and args.inputs.strip().lower() == "none":
        builtin = []
    else:
        builtin = split_csv(args.inputs) if args.inputs is not None else (["sgbm", "bm"] if not args.pred else [])
    inputs = [{"name": n} for n in builtin] + [parse_pred(p, args) for p in args.pred or []]
    if not args.pred and (any(v is not None for v in (args.pred_format, args.pred_scale, args.pred_invalid))
                          or args.negate):
        raise ConfigError("--pred-format / --pred-scale / --pred-invalid / --negate apply to --pred inputs, "
                          "and none is given")
    by_name = {i["name"]: i for i in inputs}
    for item in args.pred_right or []:
        if "=" not in item:
            raise ConfigError(f"--pred-right expects NAME=DIR, got '{item}'")
        name, folder = item.split("=", 1)
        if by_name.get(name, {}).get("type") != "files":
            raise ConfigError(f"--pred-right {name}: no --pred {name}=DIR to pair it with")
        by_name[name]["right_root"] = str(Path(folder).expanduser().resolve())
    if not inputs:
        raise ConfigError("no input disparity: give --inputs and/or --pred")
    return inputs


def _config_from_flags(args, params) -> RunConfig:
    """The run the flags alone describe (no config file)."""
    names = split_csv(args.dataset) or ["sample"]
    if args.root and len(names) > 1:
        raise ConfigError("--root applies to one --dataset; use a --config file for several")
    ds = [DatasetSpec(name=n, root=args.root, split=args.split, frames=split_csv(args.frames) or None,
                      limit=args.limit, skip_missing=bool(args.skip_missing)) for n in names]
    inputs = _inputs_from_flags(args)
    mnames = split_csv(getattr(args, "methods", None))
    unknown_p = set(params) - set(mnames) if mnames else set()
    if unknown_p:
        raise ConfigError(f"--param names methods not in --methods: {sorted(unknown_p)}")
    if params and not mnames:
        raise ConfigError("--param needs --methods")
    methods = [MethodSpec(name=n, params=params.get(n, {})) for n in mnames]
    _apply_bindings(methods, args)
    return RunConfig(datasets=ds, inputs=inputs, methods=methods, methods_auto=not mnames,
                     reldepth=reldepth_spec(getattr(args, "reldepth", None) or "auto",
                                            getattr(args, "reldepth_orientation", None)))


def _run_flags(cfg: RunConfig, args, over_file: bool) -> List[str]:
    """Protocol, timing, cache and policy flags; over a config file each changed value is said."""
    said = []
    before = cfg.protocol
    cfg.protocol = protocol_from_args(args, cfg.protocol)
    if over_file and cfg.protocol != before:
        said.append(f"protocol {_short(cfg.protocol)} (from the flags) overrides the config's protocol "
                    f"{_short(before)}")
    new = {"repeats": args.repeats, "warmup": args.warmup, "cache_dir": args.cache_dir or None,
           "skip_missing": True if args.skip_missing else None,
           "sanity_check": False if getattr(args, "no_sanity_check", False) else None,
           "keep_going": True if getattr(args, "keep_going", False) else None}
    flags = {"repeats": "--repeats", "warmup": "--warmup", "cache_dir": "--cache-dir", "skip_missing": "--skip-missing",
             "sanity_check": "--no-sanity-check", "keep_going": "--keep-going"}
    for key, v in new.items():
        if v is None:
            continue
        old = getattr(cfg, key)
        setattr(cfg, key, v)
        if over_file and old != v and key != "skip_missing":
            said.append(f"{flags[key]} overrides the config's {key} ({old!r} -> {v!r})")
    return said


def config_from_args(args) -> RunConfig:
    """A :class:`RunConfig` from the flags of ``confbench run`` (alone or over ``--config``):
    every flag is applied or refused, and each one that replaced a value of the config file is
    listed in ``cfg.overrides`` (printed, stored in run.json, shown in the table footers)."""
    params = _method_params(args)
    if getattr(args, "config", None):
        cfg, said = _config_over_file(args, params)
    else:
        cfg, said = _config_from_flags(args, params), []
    said += _run_flags(cfg, args, over_file=bool(getattr(args, "config", None)))
    if getattr(args, "config", None) and getattr(args, "out", None) and cfg.out and \
            Path(args.out).resolve() != Path(cfg.out).resolve():
        said.append(f"--out {args.out} overrides the config's out ({cfg.out})")
    cfg.overrides = said
    return cfg
