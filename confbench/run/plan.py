"""Planning: a configuration -> the list of tasks, resolved once, with every problem found up front.

A :class:`Task` is one (dataset, frame, input network) with the methods that apply to it. Planning
resolves everything a run depends on before any work starts, so a typo fails in well under a
second instead of after minutes of compute:

* method names (did-you-mean), every parameter's name, type and value (the method's ``validate``),
  label uniqueness, the input a precomputed method belongs to;
* the relative-depth prior (``auto`` -> the best offline provider, built once to validate it);
* frames, through each dataset adapter's public :meth:`~confbench.datasets.base.DatasetAdapter.scan`
  (``kitti`` / ``middlebury`` resolve to the layout found at the root);
* prediction files (missing, ambiguous) and their scale (:mod:`confbench.run.sanity`);
* the key of every task and (task, method): content identities of the files read, fully resolved
  parameters, model checksums, the protocol and confbench's version (:mod:`confbench.identity`).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Dict, List, Optional, Tuple

from .. import __version__
from ..config import DatasetSpec, MethodSpec, RunConfig
from ..errors import ConfbenchError, ConfigError, DatasetError, InputError
from ..frame import Frame
from ..naming import slug
from ..results.records import RESULTS_FORMAT
from ..identity import files_identity, stable_hash
from .sources import get_prior, get_source
from .training_frames import check_training_frames


#: methods not run when ``methods = "auto"``: they need parameters a user must give
_NOT_AUTO_FAMILIES = {"precomputed"}
_NOT_AUTO_METHODS = {"onnx"}


@dataclass
class MethodPlan:
    """One configured method of a run: its label, the built method, and the input it is bound to
    (``None``: every input). ``record`` is the method's full description for run.json."""

    label: str
    method: Any                      # confbench.methods.base.ConfidenceMethod
    record: Dict[str, Any]
    bound_input: Optional[str] = None

    @property
    def needs(self) -> set:
        return set(self.method.needs) | set(self.method.optional_needs)


@dataclass
class Task:
    """One (dataset, frame, input) and its methods; ``todo`` are the labels to compute (the others
    are stored under an unchanged key). Picklable: executors ship tasks to workers."""

    dataset: str
    frame: Frame
    input_spec: Dict[str, Any]
    methods: List[MethodPlan]
    reldepth: Any
    protocol: Dict[str, Any]
    cache_dir: Optional[str]
    frame_key: str = ""
    method_keys: Dict[str, str] = field(default_factory=dict)
    key_parts: Dict[str, Any] = field(default_factory=dict)
    todo: List[str] = field(default_factory=list)
    warmup: int = 1
    repeats: int = 1
    isolate_timing: bool = True
    #: {"dir", "fmt"}: write each method's map of this frame there (confbench.run.confmaps)
    save_confidence: Optional[Dict[str, str]] = None
    save_maps: bool = False
    sanity_check: bool = True
    #: the store mode (:mod:`confbench.results.store`)
    store: str = "exact"

    @property
    def input_name(self) -> str:
        return self.input_spec["name"]

    @property
    def key(self) -> str:
        return f"{self.dataset}|{self.input_name}|{self.frame.frame_id}"

    @property
    def protocol_obj(self):
        """The task's protocol as a :class:`~confbench.metrics.protocol.Protocol`."""
        from ..metrics.protocol import Protocol

        return Protocol.from_dict(self.protocol)

    def relpath(self) -> str:
        return f"{slug(self.dataset)}/{slug(self.input_name)}/{slug(self.frame.frame_id)}"


# --------------------------------------------------------------------------- methods


def resolve_methods(cfg: RunConfig) -> List[MethodSpec]:
    """The configured method specs (``auto``: every registered method whose family runs without
    user parameters, in family order); unknown names fail with a did-you-mean error."""
    from ..methods import METHODS, method_names
    from ..methods.base import FAMILIES

    if cfg.methods_auto or not cfg.methods:
        specs = []
        for name in method_names():
            rec = METHODS.get(name)
            if rec.family in _NOT_AUTO_FAMILIES or name in _NOT_AUTO_METHODS or name.startswith("_") or not rec.auto:
                continue
            specs.append((FAMILIES.index(rec.family) if rec.family in FAMILIES else 99, name))
        # methods = "auto" plus the ones a run adds by name (SEDNet's maps bound with --pred ...:log_sigma=)
        return [MethodSpec(name=n) for _, n in sorted(specs)] + list(cfg.methods)
    labels = [m.key for m in cfg.methods]
    dup = sorted({lab for lab in labels if labels.count(lab) > 1})
    if dup:
        raise ConfigError(f"method labels must be unique; repeated: {dup} (give each a label)")
    for m in cfg.methods:
        METHODS.get(m.name)  # did-you-mean error early
    return list(cfg.methods)


def build_methods(cfg: RunConfig, specs: List[MethodSpec], input_names: List[str]) -> List[MethodPlan]:
    """Build every method with its resolved parameters (names, types and values checked) and bind
    precomputed methods to their input network."""
    from ..methods import get_method

    plans = []
    for s in specs:
        try:
            m = get_method(s.name, **s.params)
        except ConfigError as exc:
            raise ConfigError(f"method '{s.key}': {exc}" if s.key not in str(exc) else str(exc)) from None
        bound = None
        if m.family == "precomputed":
            bound = _bound_input(s, input_names)
        elif s.input is not None:
            if s.input not in input_names:
                raise ConfigError(f"method '{s.key}': input = '{s.input}' is not an input of this run "
                                  f"(inputs: {input_names})")
            bound = s.input
        plans.append(MethodPlan(label=s.key, method=m, record=m.describe(), bound_input=bound))
    return plans


def _bound_input(s: MethodSpec, input_names: List[str]) -> Optional[str]:
    """The input a precomputed confidence belongs to: ``input = NAME``, else the input named like the
    method's label (case-insensitive); ``all_inputs = true`` applies it everywhere (said in run.json)."""
    if s.all_inputs:
        return None
    if s.input is not None:
        if s.input not in input_names:
            raise ConfigError(f"method '{s.key}': input = '{s.input}' is not an input of this run "
                              f"(inputs: {input_names})")
        return s.input
    same = [n for n in input_names if n.lower() == s.key.lower()]
    if len(same) == 1:
        return same[0]
    if len(input_names) == 1 and s.key == s.name:
        return input_names[0]
    raise ConfigError(f"method '{s.key}' reads precomputed confidence maps made for one input network, "
                      f"but this run has inputs {input_names}: say which with input = \"NAME\" in the "
                      f"method's config entry (or --bind {s.key}=NAME), or all_inputs = true to score "
                      f"the same maps against every input")


# --------------------------------------------------------------------------- frames


def dataset_adapter(d: DatasetSpec):
    """The adapter for a dataset spec; ``folder`` datasets may carry their layout inline (``layout = {...}``)."""
    from ..datasets import get_dataset

    if d.name == "folder" and "layout" in d.options:
        from ..datasets.generic import FolderDataset, FolderLayout

        return FolderDataset(FolderLayout.from_dict(d.options["layout"], f"dataset '{d.key}' layout"))
    extra = sorted(set(d.options) - {"layout"})
    if extra or "layout" in d.options:
        raise ConfigError(f"dataset '{d.key}': unknown keys {sorted(d.options)} for adapter '{d.name}'")
    return get_dataset(d.name)


def discover(cfg: RunConfig) -> Tuple[Dict[str, List[Frame]], Dict[str, List[str]], List[str]]:
    """Frames per dataset label (sorted), the problems seen (reported, never silent) and notes
    (e.g. "kitti: KITTI 2015 layout detected"). Family names are resolved in ``cfg`` in place."""
    frames, problems, notes = {}, {}, []
    labels = [d.key for d in cfg.datasets]
    if len(set(labels)) != len(labels):
        raise ConfigError(f"dataset labels must be unique: {labels}")
    for d in cfg.datasets:
        ad = dataset_adapter(d)
        concrete = ad.resolve(d.root)
        if concrete is not ad:
            notes.append(f"dataset '{d.key}': {concrete.name} layout detected at the root")
            if d.label is None:
                d.label = d.name
            d.name = concrete.name
            ad = concrete
        found, probs = ad.scan(d.root, d.split)
        if probs and not (d.skip_missing or cfg.skip_missing):
            raise DatasetError(f"{d.key} at {d.root}: " + "; ".join(probs[:5]) +
                               (f" ... ({len(probs)} problems)" if len(probs) > 5 else "") +
                               " (use --skip-missing to evaluate the complete frames only)")
        if d.frames:
            ids = {f.frame_id: f for f in found}
            unknown = [i for i in d.frames if i not in ids]
            if unknown:
                raise ConfigError(f"{d.key}: frames {unknown} not found (found: {sorted(ids)[:10]}...)")
            found = [ids[i] for i in d.frames]
        if d.limit:
            found = found[: d.limit]
        if not found:
            raise ConfigError(f"{d.key} at {d.root}: no frames")
        frames[d.key] = [f if f.dataset == d.key else _relabel(f, d.key) for f in found]
        problems[d.key] = probs
    return frames, problems, notes


def _relabel(frame: Frame, label: str) -> Frame:
    return replace(frame, meta={**frame.meta, "adapter_dataset": frame.dataset}, dataset=label)


# --------------------------------------------------------------------------- priors and inputs

def resolve_reldepth(spec):
    """``auto`` -> the best provider available offline (a real model if one is found); else as given."""
    if spec == "auto":
        from ..reldepth import best_offline_provider

        return best_offline_provider()
    return spec


def _input_specs(cfg: RunConfig) -> List[Dict[str, Any]]:
    """The run's inputs; a name a dataset asks for (``inputs = [...]``) that no input entry has is
    the built-in input of that name (as on the command line), or an error listing the known ones."""
    from ..inputs.base import INPUTS

    names = [s["name"] for s in cfg.inputs]
    if len(set(names)) != len(names):
        raise ConfigError(f"input names must be unique: {names}")
    for d in cfg.datasets:
        for n in d.inputs or []:
            if n in names:
                continue
            if n not in INPUTS or n == "files":
                raise ConfigError(f"dataset '{d.key}' asks for input '{n}', which is neither an input of this run "
                                  f"({', '.join(names) or 'none'}) nor a built-in input "
                                  f"({', '.join(k for k in INPUTS.names() if k != 'files')})")
            cfg.inputs.append({"name": n})
            names.append(n)
    return cfg.inputs


def _inputs_of(cfg: RunConfig, d: DatasetSpec) -> List[Dict[str, Any]]:
    out = []
    for spec in _input_specs(cfg):
        only = spec.get("datasets")
        if only is not None and d.key not in only:
            continue
        if d.inputs is not None and spec["name"] not in d.inputs:
            continue
        out.append({k: v for k, v in spec.items() if k not in ("datasets", "sanity_check")})
    return out


def _data_files(obj, frame: Frame) -> Dict[str, Any]:
    """``obj.data_files(frame)`` (files an input or a prior reads), ``{}`` where it reads none;
    a file that cannot be found is keyed by the problem (the task then fails with it)."""
    fn = getattr(obj, "data_files", None)
    if fn is None:
        return {}
    try:
        return files_identity(fn(frame))
    except ConfbenchError as exc:
        return {"problem": str(exc)}


def _frame_files(frame: Frame) -> Dict[str, Any]:
    files = {"gt": frame.gt.path if frame.gt else None, "left": frame.left_path, "right": frame.right_path}
    files.update({f"mask:{k}": m.path for k, m in frame.masks.items()})
    return files_identity(files)


def task_keys(task: Task, source, prior) -> None:
    """Fill ``task.frame_key`` / ``task.method_keys`` / ``task.key_parts`` from what the task reads."""
    gt = task.frame.gt
    parts = {
        "format": RESULTS_FORMAT, "confbench": __version__, "protocol": task.protocol,
        "frame": {"files": _frame_files(task.frame), "gt_decoding": [gt.fmt, gt.scale, gt.invalid, gt.negate] if gt else None,
                  "masks": {k: list(m.true_values) for k, m in sorted(task.frame.masks.items())}},
        "input": {"source": source.describe(), "files": _data_files(source, task.frame)},
        "sanity_check": task.sanity_check, "store": task.store,
    }
    task.frame_key = stable_hash(parts)
    task.key_parts = {"frame": parts}
    prior_part = None
    for mp in task.methods:
        mparts = {"frame_key": task.frame_key, "method": mp.record,
                  "files": files_identity(mp.method.files(task.frame)) if mp.method.record.files else {}}
        if "reldepth" in mp.needs:
            if prior_part is None:
                prior_part = ({"spec": prior.describe(), "files": _data_files(prior, task.frame)}
                              if prior is not None else None)
            mparts["reldepth"] = prior_part
        task.method_keys[mp.label] = stable_hash(mparts)
        task.key_parts[mp.label] = mparts


# --------------------------------------------------------------------------- the plan


@dataclass
class Plan:
    tasks: List[Task]
    methods: List[MethodPlan]
    reldepth: Any
    frames: Dict[str, List[str]]
    dataset_problems: Dict[str, List[str]]
    missing_inputs: List[str]
    notes: List[str]
    overrides: List[str]


def make_plan(cfg: RunConfig, protocol, cache_dir: Optional[str]) -> Plan:
    """Resolve ``cfg`` into tasks (see the module docstring); raises before any work on every
    problem that can be known now."""
    from .sanity import preflight_inputs, preflight_prior

    specs = resolve_methods(cfg)
    input_specs = _input_specs(cfg)
    input_names = [s["name"] for s in input_specs]
    methods = build_methods(cfg, specs, input_names)
    reldepth = resolve_reldepth(cfg.reldepth)
    needs = set().union(*(m.needs for m in methods)) if methods else set()
    prior = None
    if reldepth not in (None, "none") and "reldepth" in needs:
        try:
            prior = get_prior(reldepth)
        except ConfigError:
            raise
        except ConfbenchError:
            prior = None  # a model that fails to load: each frame's prior methods say why
    frames, problems, notes = discover(cfg)
    frames, said = check_training_frames(methods, frames, cfg.allow_training_frames, cfg.skip_training_frames)
    notes += said
    named = [m.label for m in methods if "reldepth" in m.method.needs] if not cfg.methods_auto else []
    if prior is not None and getattr(prior, "kind", "") == "files" and named:
        preflight_prior(prior, frames, named)
    checks = preflight_inputs(cfg, frames, _inputs_of)
    skip_ok = cfg.skip_missing or any(d.skip_missing for d in cfg.datasets)
    if checks.missing and not skip_ok:
        shown = "; ".join(checks.missing[:4]) + (f"; ... ({len(checks.missing)} in all)" if len(checks.missing) > 4 else "")
        raise InputError(f"{len(checks.missing)} prediction file(s) missing: {shown} "
                         f"(use --skip-missing to evaluate the frames that have them)")
    pdict = protocol.to_dict()
    tasks = []
    for d in cfg.datasets:
        for spec in _inputs_of(cfg, d):
            spec = {**spec, **checks.resolved.get((d.key, spec["name"]), {})}   # e.g. crop=auto settled
            source = get_source(spec)
            mine = [m for m in methods if m.bound_input in (None, spec["name"])]
            for i, fr in enumerate(frames[d.key]):
                t = Task(dataset=d.key, frame=fr, input_spec=spec, methods=mine, reldepth=reldepth,
                         protocol=pdict, cache_dir=cache_dir, warmup=cfg.warmup, repeats=cfg.repeats,
                         isolate_timing=cfg.isolate_timing, save_confidence=cfg.save_confidence, save_maps=i < cfg.save_maps, sanity_check=checks.enabled[spec["name"]],
                         store=cfg.store)
                task_keys(t, source, prior)
                tasks.append(t)
    return Plan(tasks=tasks, methods=methods, reldepth=reldepth,
                frames={k: [f.frame_id for f in v] for k, v in frames.items()}, dataset_problems=problems,
                missing_inputs=checks.missing, notes=notes + checks.notes, overrides=checks.overrides)

