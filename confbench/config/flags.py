"""Command-line flags -> the same :class:`~confbench.config.spec.RunConfig` a TOML file gives.

The flags of ``confbench run`` become a run here and only here. Over ``--config`` a flag either
replaces the file's value — and says so in ``cfg.overrides`` (console, run.json, table footers)
— or is refused when the file must say it (what to run).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from ..errors import ConfigError
from .spec import DatasetSpec, MethodSpec, RunConfig, load_config, parse_save_confidence

_REFUSED_OVER_CONFIG = (("--dataset", "dataset"), ("--root", "root"), ("--inputs", "inputs"), ("--pred", "pred"),
                        ("--pred-right", "pred_right"), ("--pred-format", "pred_format"),
                        ("--pred-scale", "pred_scale"), ("--pred-invalid", "pred_invalid"), ("--negate", "negate"),
                        ("--methods", "methods"))
_PROTOCOL_FLAGS = (("--pooling", "pooling"), ("--ties", "ties"), ("--mask", "mask"), ("--max-disp", "max_disp"),
                   ("--holes", "holes"), ("--density-steps", "density_steps"))
_PRED_OPTS = {"fmt": str, "scale": float, "invalid": float, "negate": bool, "pattern": str, "crop": str,
              "sigma": str, "log_sigma": str}
#: --pred options that bind SEDNet's own uncertainty maps to the prediction (method ``sednet``)
_SIGMA_OPTS = {"sigma": "sigma", "log_sigma": "log_sigma"}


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
            path, opts = _prior_options(path) if kind == "files" else (path, {})
            spec = {"type": kind, key: str(Path(path).expanduser().resolve()) if kind == "files" or Path(path).exists() else path,
                    **opts}
            if orientation:
                spec["orientation"] = orientation
            return spec
        if kind == "simulated":
            return {"type": "simulated", "strength": float(path)}
    return {"type": "model", "model": text}


_PRIOR_OPTS = ("colormap", "fmt", "pattern", "invalid", "orientation", "convert")


def _prior_options(text: str):
    """``DIR[:colormap=plasma][:fmt=png]...`` -> (DIR, options); a ':' not followed by a known
    option belongs to the folder name."""
    parts = text.split(":")
    folder, opts = parts[0], {}
    for part in parts[1:]:
        key, has_value, val = part.partition("=")
        if key not in _PRIOR_OPTS or not has_value:
            if not opts:
                folder += ":" + part
                continue
            raise ConfigError(f"--reldepth files:{text}: unknown option '{part}' (known: {', '.join(_PRIOR_OPTS)})")
        opts[key] = _parse_value(val) if key == "invalid" else val
    return folder, opts


def protocol_from_args(args, base):
    """The protocol flags over ``base`` (a preset name or a table of fields)."""
    over = {k: getattr(args, k) for _, k in _PROTOCOL_FLAGS if getattr(args, k, None) is not None}
    if getattr(args, "metric", None):
        from ..metrics.criteria import parse_metrics

        over.update(parse_metrics(args.metric))
    name = getattr(args, "protocol", None) or (base if isinstance(base, str) else None)
    if isinstance(base, dict) and not getattr(args, "protocol", None):
        return {**base, **over}
    if over:
        return {"base": name or "default", **over}
    return name or "default"


def parse_pred(text: str, args=None) -> dict:
    """``NAME=DIR[:fmt=F][:scale=S][:invalid=V][:negate][:pattern=P][:crop=C]`` -> a ``files`` input spec.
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
    for key, kind in _SIGMA_OPTS.items():
        if key in opts:
            if "sednet" in spec:
                raise ConfigError(f"--pred {name}: give sigma= or log_sigma=, not both")
            spec["sednet"] = {"root": str(Path(opts.pop(key)).expanduser().resolve()), "kind": kind}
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


#: ``confbench run`` with no dataset and no method given: every family that runs on the bundled
#: sample, with one or more methods each, chosen to finish in about a minute on 2 cores
DEFAULT_RUN_METHODS = ("ddcv", "ccnn", "lgc", "otb", "sednet-head", "da", "dvm", "lrc", "dtd", "var", "zsad")
DEFAULT_RUN_NOTE = ("default run: the bundled sample (4 scenes, 2 built-in matchers as input networks), methods "
                    f"{', '.join(DEFAULT_RUN_METHODS)} (prior-guided, learned ONNX, SEDNet head, hand-crafted, "
                    "cost-volume), 200 bootstrap resamples, no untimed warm-up call (Table III: the median over "
                    "the 8 frames); --methods auto runs every method")


def _config_from_flags(args, params) -> RunConfig:
    """The run the flags alone describe (no config file)."""
    if not args.dataset and args.root:
        from ..datasets.detect import detect_dataset

        name, note = detect_dataset(args.root)
        args.dataset = name
        cfg = _config_from_flags_given(args, params)
        cfg.notes = [note]
        return cfg
    if not args.dataset and not getattr(args, "methods", None) and not args.pred and args.inputs is None:
        cfg = _config_from_flags_given(args, params, methods=DEFAULT_RUN_METHODS)
        cfg.n_boot, cfg.warmup, cfg.notes = 200, 0, [DEFAULT_RUN_NOTE]
        return cfg
    return _config_from_flags_given(args, params)


def _sednet_methods(inputs: List[dict], taken: set) -> List[MethodSpec]:
    """``--pred NAME=DIR:log_sigma=DIR2`` (or ``sigma=``): the method ``sednet`` reading DIR2, bound
    to input NAME (labelled ``sednet``, further ones ``sednet-NAME``); removes the key from the spec."""
    out = []
    for spec in inputs:
        s = spec.pop("sednet", None)
        if s is None:
            continue
        label = "sednet" if "sednet" not in taken else f"sednet-{spec['name']}"
        taken.add(label)
        out.append(MethodSpec(name="sednet", label=None if label == "sednet" else label,
                              params={"root": s["root"], "kind": s["kind"]}, input=spec["name"]))
    return out


def expand_families(names: List[str]) -> List[str]:
    """``family:F`` entries of ``--methods`` -> the family's methods that run without user
    parameters (as ``auto`` picks them, in registry order); other names stay as they are."""
    if not any(n.startswith("family:") for n in names):
        return names
    from ..methods import METHODS, method_names
    from ..methods.base import FAMILIES

    out: List[str] = []
    for n in names:
        if not n.startswith("family:"):
            out.append(n)
            continue
        fam = n.split(":", 1)[1]
        if fam not in FAMILIES:
            from difflib import get_close_matches

            near = get_close_matches(fam, FAMILIES, n=1)
            raise ConfigError(f"--methods {n}: unknown family {fam!r}" + (f"; did you mean 'family:{near[0]}'?" if near
                              else "") + f" (families: {', '.join(FAMILIES)})")
        picked = [m for m in method_names() if METHODS.get(m).family == fam and METHODS.get(m).auto
                  and not m.startswith("_")]
        if not picked:
            raise ConfigError(f"--methods {n}: no method of that family runs without parameters; name them")
        out += [m for m in picked if m not in out]
    return out


def _config_from_flags_given(args, params, methods=()) -> RunConfig:
    names = split_csv(args.dataset) or ["sample"]
    if args.root and len(names) > 1:
        raise ConfigError("--root applies to one --dataset; use a --config file for several")
    ds = [DatasetSpec(name=n, root=args.root, split=args.split, frames=split_csv(args.frames) or None,
                      limit=args.limit, skip_missing=bool(args.skip_missing)) for n in names]
    inputs = _inputs_from_flags(args)
    mnames = expand_families(split_csv(getattr(args, "methods", None))) or list(methods)
    if mnames == ["auto"]:
        mnames = []  # every method whose inputs the run has
    unknown_p = set(params) - set(mnames) if mnames else set()
    if unknown_p:
        raise ConfigError(f"--param names methods not in --methods: {sorted(unknown_p)}")
    if params and not mnames:
        raise ConfigError("--param needs --methods")
    methods = [MethodSpec(name=n, params=params.get(n, {})) for n in mnames]
    methods += _sednet_methods(inputs, {m.key for m in methods})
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
           "keep_going": True if getattr(args, "keep_going", False) else None,
           "isolate_timing": False if getattr(args, "no_timing_isolation", False) else None,
           "save_confidence": parse_save_confidence(getattr(args, "save_confidence", None)),
           "allow_training_frames": True if getattr(args, "allow_training_frames", False) else None,
           "skip_training_frames": True if getattr(args, "skip_training_frames", False) else None}
    flags = {"repeats": "--repeats", "warmup": "--warmup", "cache_dir": "--cache-dir", "skip_missing": "--skip-missing",
             "sanity_check": "--no-sanity-check", "keep_going": "--keep-going",
             "isolate_timing": "--no-timing-isolation", "save_confidence": "--save-confidence",
             "allow_training_frames": "--allow-training-frames", "skip_training_frames": "--skip-training-frames"}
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
