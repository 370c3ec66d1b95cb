"""The benchmark runner: datasets x input networks x methods -> a results folder.

The unit of work is a :class:`Task`: one (dataset, frame, input network) with
all its methods. A task loads the frame, obtains the input disparity (from
files or a built-in matcher), the relative depth prior and the images, runs
every method (timed), and evaluates each confidence map under the protocol.
Tasks are independent and picklable, so an executor (serial, a process pool,
a Dask cluster; see :mod:`confbench.executors`) can run them anywhere; only the
driver writes the results folder.

Results folder (the interface between ``run`` and ``table``/``plot``)::

    run.json          config, protocol (with its description), methods, versions,
                      machine, git revision, counts of skipped frames
    tasks/            one JSON per finished task (+ .npz with the evaluated pixels
                      when the protocol pools pixels over a dataset); written
                      atomically; a restarted run skips tasks already there
    per_frame.csv     one row per (dataset, input, frame, method)
    summary.csv       one row per (dataset, input, method), incl. "optimal"
    curves.npz        aggregated ROC curves, key "dataset|input|method"
    maps/             confidence maps of the first frame(s), for figures
    tables/, plots/   written by ``confbench table`` / ``confbench plot``
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import re
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from .atomic import atomic_write_json, atomic_write_text, atomic_write_with
from .config import DatasetSpec, MethodSpec, RunConfig
from .errors import ConfbenchError, ConfigError, InputError, MissingInputError
from .frame import Frame, Inputs

RESULTS_FORMAT = 1
OPTIMAL = "optimal"

#: methods not run when ``methods = "auto"``: they need parameters a user must give
_NOT_AUTO_FAMILIES = {"precomputed"}
_NOT_AUTO_METHODS = {"onnx"}


# --------------------------------------------------------------------------- tasks


@dataclass
class Task:
    dataset: str                 # dataset label
    frame: Frame
    input_spec: Dict[str, Any]
    methods: List[Tuple[str, str, Dict[str, Any]]]   # (label, registered name, params)
    reldepth: Any
    protocol: Dict[str, Any]
    cache_dir: Optional[str]
    warmup: int = 1
    repeats: int = 1
    save_pixels: bool = False
    save_maps: bool = False

    @property
    def input_name(self) -> str:
        return self.input_spec["name"]

    @property
    def key(self) -> str:
        return f"{self.dataset}|{self.input_name}|{self.frame.frame_id}"

    def relpath(self) -> str:
        return f"{slug(self.dataset)}/{slug(self.input_name)}/{slug(self.frame.frame_id)}"

    def fingerprint(self) -> str:
        d = {"input": self.input_spec, "methods": self.methods, "reldepth": self.reldepth,
             "protocol": self.protocol, "frame": self.frame.frame_id, "dataset": self.dataset,
             "gt": str(self.frame.gt.path) if self.frame.gt else None}
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def slug(text: str) -> str:
    """A file-name-safe version of a label (frame ids may contain '/')."""
    return re.sub(r"[^A-Za-z0-9._+-]+", "_", text).strip("_") or "_"


_METHOD_CACHE: Dict[str, Any] = {}
_WARM: set = set()


def _get_method_cached(name: str, params: Dict[str, Any]):
    from .methods import get_method

    key = name + json.dumps(params, sort_keys=True, default=str)
    if key not in _METHOD_CACHE:
        _METHOD_CACHE[key] = get_method(name, **params)
    return _METHOD_CACHE[key]


_SOURCE_CACHE: Dict[str, Any] = {}


def _get_source(spec: Dict[str, Any]):
    from .inputs.base import make_input

    key = json.dumps(spec, sort_keys=True, default=str)
    if key not in _SOURCE_CACHE:
        _SOURCE_CACHE[key] = make_input(spec)
    return _SOURCE_CACHE[key]


_PRIOR_CACHE: Dict[str, Any] = {}


def _get_prior(spec):
    from .reldepth import make_reldepth

    key = json.dumps(spec, sort_keys=True, default=str)
    if key not in _PRIOR_CACHE:
        _PRIOR_CACHE[key] = make_reldepth(spec)
    return _PRIOR_CACHE[key]


def rank_confidence(conf: np.ndarray, higher_is_better: bool) -> np.ndarray:
    """Confidence oriented so that larger = more confident; non-finite -> -inf (least confident)."""
    c = conf.astype(np.float32, copy=True)
    if not higher_is_better:
        np.negative(c, out=c)
    c[~np.isfinite(c)] = -np.inf
    return c


def prior_disparity_spearman(rel: np.ndarray, disp: np.ndarray, max_pixels: int = 200_000) -> Optional[float]:
    """Spearman rank correlation of a relative-depth prior (larger = closer) with a disparity map
    (larger = closer) on the pixels where both are finite; None with fewer than 100 such pixels or a
    constant map. A negative value suggests a prior of the wrong orientation (depth given as
    ``closer``). At most ``max_pixels`` pixels are used (a regular subsample, deterministic)."""
    from scipy.stats import rankdata

    both = np.flatnonzero(np.isfinite(rel) & np.isfinite(disp))
    if both.size < 100:
        return None
    if both.size > max_pixels:
        both = both[:: -(-both.size // max_pixels)]
    a, b = rankdata(rel.ravel()[both]), rankdata(disp.ravel()[both])
    a -= a.mean()
    b -= b.mean()
    den = float(np.sqrt((a * a).sum() * (b * b).sum()))
    return float((a * b).sum() / den) if den > 0 else None


def _prior_warnings(out: Path) -> List[str]:
    """One line per (dataset, input) whose prior is anti-correlated with the input disparity on some frames."""
    neg: Dict[str, List[Tuple[str, float]]] = {}
    seen: Dict[str, int] = {}
    for f in sorted((out / "tasks").rglob("*.json")):
        try:
            d = json.loads(f.read_text())
        except (OSError, ValueError):
            continue
        rho = d.get("meta", {}).get("prior_spearman")
        if rho is None:
            continue
        ds, inp, fid = d["key"].split("|", 2)
        seen[f"{ds}|{inp}"] = seen.get(f"{ds}|{inp}", 0) + 1
        if rho < 0:
            neg.setdefault(f"{ds}|{inp}", []).append((fid, rho))
    lines = []
    for k, items in sorted(neg.items()):
        ds, inp = k.split("|", 1)
        med = float(np.median([r for _, r in items]))
        lines.append(f"the relative-depth prior is anti-correlated with input '{inp}' on {len(items)} of {seen[k]} "
                     f"frame(s) of {ds} (median Spearman {med:.2f}, e.g. frame {items[0][0]}): it must be "
                     f"larger = closer; if the files hold depth, pass --reldepth-orientation farther "
                     f"(or orientation = \"farther\" in the config)")
    return lines


def run_task(task: Task) -> Dict[str, Any]:
    """Run one (dataset, frame, input) with all its methods. Never raises on expected problems:
    they become rows with status 'skipped' and a reason (counted in the summary)."""
    from .metrics.disparity import disparity_errors, fill_holes_kitti
    from .metrics.pooling import frame_result
    from .metrics.protocol import Protocol, valid_pixels

    protocol = Protocol.from_dict(task.protocol)
    frame = task.frame
    base = {"dataset": task.dataset, "input": task.input_name, "frame": frame.frame_id}
    out: Dict[str, Any] = {"key": task.key, "fingerprint": task.fingerprint(), "rows": [],
                           "curves": {}, "meta": {"host": platform.node(), "pid": os.getpid()}}

    def skip_all(reason: str, status: str = "skipped"):
        for label, _, _ in task.methods:
            out["rows"].append({**base, "method": label, "status": status, "reason": reason})
        out["rows"].append({**base, "method": OPTIMAL, "status": status, "reason": reason})
        return out

    try:
        gt = frame.load_gt()
        masks = frame.load_masks(gt)
        source = _get_source(task.input_spec)
        maps = source.provide(frame, Path(task.cache_dir) / "inputs" if task.cache_dir else None)
    except ConfbenchError as exc:
        return skip_all(f"{type(exc).__name__}: {exc}")
    disp = maps.disparity
    if disp.shape != gt.shape:
        return skip_all(f"InputError: input '{task.input_name}' disparity is {disp.shape[0]}x{disp.shape[1]} "
                        f"but the GT of {frame.frame_id} is {gt.shape[0]}x{gt.shape[1]}")
    if protocol.mask not in masks:
        return skip_all(f"mask '{protocol.mask}' not available for this frame (has {sorted(masks)})")
    eval_disp = fill_holes_kitti(disp) if protocol.holes == "fill" else disp
    valid = valid_pixels(gt, masks, eval_disp, protocol)
    n_gt = int(valid_pixels(gt, masks, None, protocol).sum())
    n_eval = int(valid.sum())
    h, w = disp.shape
    common = {**base, "host": platform.node(), "height": h, "width": w, "n_gt": n_gt, "n_eval": n_eval,
              "coverage": (n_eval / n_gt) if n_gt else 0.0}
    if n_eval == 0:
        return skip_all("no valid pixel to evaluate (empty mask)" if n_gt == 0 else
                        "the input disparity covers none of the valid GT pixels", status="empty")
    errs = disparity_errors(eval_disp, gt, valid)
    common.update({"input_epe": errs["epe"], "input_bad3": errs["bad3"], "input_d1": errs["d1"]})
    abs_err = np.abs(eval_disp[valid] - gt[valid]).astype(np.float64)
    gt_vals = gt[valid].astype(np.float64) if protocol.d1_auc else None

    # Inputs for the methods; load only what some method needs
    needs = set()
    methods = []
    for label, name, params in task.methods:
        try:
            m = _get_method_cached(name, params)
        except ConfbenchError as exc:
            out["rows"].append({**common, "method": label, "status": "skipped", "reason": str(exc)})
            continue
        methods.append((label, m))
        needs |= set(m.needs)
    inputs = Inputs(disparity=disp, right_disparity=maps.right_disparity, stack=maps.stack,
                    cost_volume=maps.cost_volume, right_cost_volume=maps.right_cost_volume,
                    aux=dict(maps.aux), frame_id=frame.frame_id, dataset=task.dataset, input_name=task.input_name,
                    ndisp=frame.ndisp)
    problems: Dict[str, str] = {}
    if needs & {"left_image", "reldepth"}:
        try:
            inputs.left_image = frame.load_left()
        except ConfbenchError as exc:
            problems["left_image"] = problems["reldepth"] = str(exc)
    if "right_image" in needs:
        try:
            inputs.right_image = frame.load_right()
        except ConfbenchError as exc:
            problems["right_image"] = str(exc)
    if "reldepth" in needs and task.reldepth not in (None, "none") and "reldepth" not in problems:
        try:
            prior = _get_prior(task.reldepth)
            rel = prior.provide(frame, inputs.left_image, gt,
                                cache_dir=Path(task.cache_dir) / "reldepth" if task.cache_dir else None)
            if rel.shape != disp.shape:
                raise InputError(f"relative depth for {frame.frame_id} is {rel.shape}, disparity is {disp.shape}")
            inputs.reldepth = rel
            out["meta"]["reldepth"] = prior.describe()
            rho = prior_disparity_spearman(rel, disp)
            out["meta"]["prior_spearman"] = rho
            if rho is not None and rho < 0:
                out["meta"].setdefault("warnings", []).append(
                    f"relative depth of {task.dataset}/{frame.frame_id} is anti-correlated with input "
                    f"'{task.input_name}' (Spearman {rho:.2f})")
        except ConfbenchError as exc:
            problems["reldepth"] = str(exc)
    out["meta"]["input"] = source.describe()

    pixels = {"err": abs_err.astype(np.float32)} if task.save_pixels else None
    if pixels is not None and gt_vals is not None:
        pixels["gt"] = gt_vals.astype(np.float32)
    conf_maps = {}
    mp = h * w / 1e6
    for label, m in methods:
        row = {**common, "method": label, "family": m.family}
        missing = sorted(set(m.needs) - inputs.available())
        if missing:
            why = problems.get(missing[0], "not provided by this input/dataset")
            row.update(status="unavailable", reason=f"needs '{missing[0]}': {why}")
            out["rows"].append(row)
            continue
        try:
            wkey = label + str(m.params)
            if wkey not in _WARM:
                for _ in range(max(task.warmup, 0)):
                    m(inputs)
                _WARM.add(wkey)
            times = []
            for _ in range(max(task.repeats, 1)):
                t0 = time.perf_counter()
                conf = m(inputs)
                times.append(time.perf_counter() - t0)
        except MissingInputError as exc:
            row.update(status="unavailable", reason=str(exc))
            out["rows"].append(row)
            continue
        except ConfbenchError as exc:
            row.update(status="skipped", reason=f"{type(exc).__name__}: {exc}")
            out["rows"].append(row)
            continue
        t = float(np.median(times))
        ranked = rank_confidence(conf, m.higher_is_better)
        res = frame_result(abs_err, ranked[valid].astype(np.float64), protocol, gt=gt_vals)
        row.update(status="ok", reason="", auc=res["auc"], opt_auc=res["opt_auc"], ratio=res["ratio"],
                   time_ms=t * 1e3, ms_per_mp=t * 1e3 / mp)
        if gt_vals is not None:
            row.update(d1_auc=res["d1_auc"], d1_opt_auc=res["d1_opt_auc"])
        out["rows"].append(row)
        out["curves"][label] = np.asarray(res["curve"], dtype=np.float64).tolist()
        if pixels is not None:
            pixels["conf/" + label] = ranked[valid]
        if task.save_maps:
            conf_maps[label] = conf.astype(np.float16) if np.all(np.isfinite(conf)) else conf
    opt = frame_result(abs_err, None, protocol, gt=gt_vals)
    orow = {**common, "method": OPTIMAL, "family": "optimal", "status": "ok", "reason": "",
            "auc": opt["opt_auc"], "opt_auc": opt["opt_auc"], "ratio": 1.0}
    if gt_vals is not None:
        orow.update(d1_auc=opt["d1_opt_auc"], d1_opt_auc=opt["d1_opt_auc"])
    out["rows"].append(orow)
    out["curves"][OPTIMAL] = np.asarray(opt["opt_curve"], dtype=np.float64).tolist()
    out["pixels"] = pixels
    if task.save_maps:
        out["maps"] = {"disparity": disp, "gt": gt, "valid": valid, **({"reldepth": inputs.reldepth}
                       if inputs.reldepth is not None else {}), **{"conf/" + k: v for k, v in conf_maps.items()}}
    return out


# --------------------------------------------------------------------------- planning


def resolve_methods(cfg: RunConfig) -> List[MethodSpec]:
    from .methods import METHODS, method_names

    if cfg.methods_auto or not cfg.methods:
        from .methods.base import FAMILIES

        specs = []
        for name in method_names():
            meta = METHODS.get(name)
            if meta["family"] in _NOT_AUTO_FAMILIES or name in _NOT_AUTO_METHODS or name.startswith("_"):
                continue
            specs.append((FAMILIES.index(meta["family"]) if meta["family"] in FAMILIES else 99, name))
        return [MethodSpec(name=n) for _, n in sorted(specs)]
    labels = [m.key for m in cfg.methods]
    dup = sorted({l for l in labels if labels.count(l) > 1})
    if dup:
        raise ConfigError(f"method labels must be unique; repeated: {dup} (give each a label)")
    for m in cfg.methods:
        METHODS.get(m.name)  # did-you-mean error early
    return list(cfg.methods)


def resolve_reldepth(cfg: RunConfig):
    if cfg.reldepth == "auto":
        from .reldepth import best_offline_provider

        return best_offline_provider()
    return cfg.reldepth


def discover(cfg: RunConfig) -> Tuple[Dict[str, List[Frame]], Dict[str, List[str]]]:
    """Frames per dataset label (sorted) and the problems seen (reported, never silent)."""
    frames, problems = {}, {}
    labels = [d.key for d in cfg.datasets]
    if len(set(labels)) != len(labels):
        raise ConfigError(f"dataset labels must be unique: {labels}")
    for d in cfg.datasets:
        ad = dataset_adapter(d)
        root = Path(d.root) if d.root else None
        ad_root = ad._root(root)
        found, probs = ad.discover(ad_root, d.split)
        found = sorted(found, key=lambda f: f.frame_id)
        if probs and not (d.skip_missing or cfg.skip_missing):
            from .errors import DatasetError

            raise DatasetError(f"{d.key} at {root}: " + "; ".join(probs[:5]) +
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
            raise ConfigError(f"{d.key} at {root}: no frames")
        found = [f if f.dataset == d.key else _relabel(f, d.key) for f in found]
        frames[d.key] = found
        problems[d.key] = list(probs)
    return frames, problems


def dataset_adapter(d: DatasetSpec):
    """The adapter for a dataset spec; ``folder`` datasets may carry their layout inline (``layout = {...}``)."""
    from .datasets import get_dataset

    if d.name == "folder" and "layout" in d.options:
        from .datasets.generic import FolderDataset, FolderLayout

        return FolderDataset(FolderLayout.from_dict(d.options["layout"], f"dataset '{d.key}' layout"))
    extra = sorted(set(d.options) - {"layout"})
    if extra or "layout" in d.options:
        raise ConfigError(f"dataset '{d.key}': unknown keys {sorted(d.options)} for adapter '{d.name}'")
    return get_dataset(d.name)


def _preflight_files(cfg: RunConfig, frames: Dict[str, List[Frame]]) -> List[str]:
    """Every (dataset, frame) whose ``files`` input has no prediction file, as messages."""
    from .inputs.base import make_input

    out = []
    for spec in cfg.inputs:
        if spec.get("type") != "files":
            continue
        src = make_input({k: v for k, v in spec.items() if k != "datasets"})
        layout = getattr(src, "layout", None)
        if layout is None:
            continue
        for d in cfg.datasets:
            if (spec.get("datasets") is not None and d.key not in spec["datasets"]) or \
                    (d.inputs is not None and spec["name"] not in d.inputs):
                continue
            for fr in frames[d.key]:
                try:
                    layout.find(fr)
                except ConfbenchError:
                    out.append(f"input '{spec['name']}' has no file for {d.key}/{fr.frame_id} under {layout.root}")
    return out


def _relabel(frame: Frame, label: str) -> Frame:
    from dataclasses import replace

    return replace(frame, meta={**frame.meta, "adapter_dataset": frame.dataset}, dataset=label)


def _validate_prior(reldepth, methods: List[MethodSpec]) -> None:
    """Build the prior once when some method needs it, so a bad spec (a typo'd key, a missing
    folder) is a ConfigError before any work instead of every frame's methods being 'unavailable'."""
    from .methods import METHODS

    needs = set()
    for m in methods:
        try:
            needs |= set(METHODS.get(m.name).get("needs", ()))
        except ConfbenchError:
            pass
    if "reldepth" in needs:
        try:
            _get_prior(reldepth)  # cached for the serial executor
        except ConfigError:
            raise
        except ConfbenchError:
            pass  # other problems (a model that fails to load, ...) stay per-frame, counted as before


def plan(cfg: RunConfig, protocol, out: Path) -> Tuple[List[Task], Dict[str, Any]]:
    methods = resolve_methods(cfg)
    reldepth = resolve_reldepth(cfg)
    if reldepth not in (None, "none"):
        _validate_prior(reldepth, methods)
    frames, problems = discover(cfg)
    input_names = [s["name"] for s in cfg.inputs]
    if len(set(input_names)) != len(input_names):
        raise ConfigError(f"input names must be unique: {input_names}")
    cache = cfg.cache_dir or str(out / "cache")
    missing = _preflight_files(cfg, frames)
    if missing and not cfg.skip_missing and not any(d.skip_missing for d in cfg.datasets):
        shown = "; ".join(missing[:4]) + (f"; ... ({len(missing)} in all)" if len(missing) > 4 else "")
        raise InputError(f"{len(missing)} prediction file(s) missing: {shown} "
                         f"(use --skip-missing to evaluate the frames that have them)")
    tasks = []
    pooled = protocol.pooling == "pooled"
    for d in cfg.datasets:
        for spec in cfg.inputs:
            only = spec.get("datasets")
            if only is not None and d.key not in only:
                continue
            if d.inputs is not None and spec["name"] not in d.inputs:
                continue
            src_spec = {k: v for k, v in spec.items() if k != "datasets"}
            for i, fr in enumerate(frames[d.key]):
                tasks.append(Task(dataset=d.key, frame=fr, input_spec=src_spec,
                                  methods=[(m.key, m.name, m.params) for m in methods],
                                  reldepth=reldepth, protocol=protocol.to_dict(), cache_dir=cache,
                                  warmup=cfg.warmup, repeats=cfg.repeats, save_pixels=pooled,
                                  save_maps=i < cfg.save_maps))
    info = {"methods": methods, "reldepth": reldepth, "frames": {k: [f.frame_id for f in v] for k, v in frames.items()},
            "dataset_problems": problems, "missing_inputs": missing}
    return tasks, info


# --------------------------------------------------------------------------- the results folder


def git_revision() -> Optional[str]:
    try:
        here = Path(__file__).resolve().parent
        r = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        if r.returncode == 0:
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                                   capture_output=True, text=True, timeout=5).stdout.strip()
            return r.stdout.strip() + ("+dirty" if dirty else "")
    except Exception:
        pass
    return None


def _write_task(out: Path, task: Task, result: Dict[str, Any]) -> None:
    base = out / "tasks" / task.relpath()
    pixels = result.pop("pixels", None)
    maps = result.pop("maps", None)
    if pixels is not None:
        atomic_write_with(base.with_suffix(".npz"), lambda b: np.savez(b, **pixels))
        result["pixels_file"] = base.with_suffix(".npz").name
    if maps:
        atomic_write_with(out / "maps" / (task.relpath() + ".npz"), lambda b: np.savez_compressed(b, **maps))
    # the JSON is written last: its presence marks the task (and its npz) complete
    atomic_write_json(base.with_suffix(".json"), result)


def _task_done(out: Path, task: Task) -> bool:
    p = out / "tasks" / (task.relpath() + ".json")
    if not p.exists():
        return False
    try:
        d = json.loads(p.read_text())
    except (OSError, ValueError):
        return False  # unreadable: recompute (cannot happen with atomic writes, but be safe)
    if d.get("fingerprint") != task.fingerprint():
        return False
    if d.get("pixels_file") and not (p.parent / d["pixels_file"]).exists():
        return False
    return True


def run(cfg: RunConfig, out, *, executor=None, progress: bool = True, force: bool = False,
        on_planned=None, log=print, memory_budget: Optional[int] = None) -> Path:
    """Run (or resume) the benchmark described by ``cfg`` into folder ``out``.

    ``memory_budget``: bytes of pooled pixels :func:`summarize` keeps in memory per
    curve before spilling to disk (None: ``pooling.DEFAULT_MEMORY_BUDGET``)."""
    from .executors import SerialExecutor
    from .metrics.protocol import get_protocol

    out = Path(out)
    protocol = get_protocol(cfg.protocol)
    cfg_dict = cfg.to_dict()
    runjson = out / "run.json"
    if runjson.exists() and not force:
        try:
            prev = json.loads(runjson.read_text())
        except ValueError:
            raise ConfigError(f"{runjson} exists but is not valid JSON; use a new --out or --force") from None
        if prev.get("fingerprint") != cfg.fingerprint():
            raise ConfigError(f"{out} holds a run with a different configuration "
                              f"(fingerprint {prev.get('fingerprint')} vs {cfg.fingerprint()}); "
                              f"use a new --out, or --force to start over there")
    tasks, info = plan(cfg, protocol, out)
    if on_planned is not None:
        on_planned(tasks, info)  # e.g. the CLI's notes, printed only once the configuration is valid
    executor = executor or SerialExecutor()
    meta = {
        "format": RESULTS_FORMAT, "tool": "confbench", "fingerprint": cfg.fingerprint(),
        "config": cfg_dict, "protocol": protocol.to_dict(), "protocol_text": protocol.describe(),
        "reldepth": info["reldepth"], "frames": info["frames"], "dataset_problems": info["dataset_problems"],
        "missing_inputs": info["missing_inputs"],
        "inputs": cfg.inputs, "executor": executor.describe(), "git": git_revision(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    from .methods import get_method
    from .timing import machine_info

    meta["methods"] = {}
    meta["method_order"] = [m.key for m in info["methods"]]
    for m in info["methods"]:
        try:
            meta["methods"][m.key] = get_method(m.name, **m.params).describe()
        except ConfbenchError as exc:
            meta["methods"][m.key] = {"name": m.name, "error": str(exc)}
    meta["machine"] = machine_info()
    meta["timing"] = {"warmup": cfg.warmup, "repeats": cfg.repeats, "statistic": "median of repeats",
                      "excludes": "file I/O, input matching, relative-depth inference"}
    meta["reldepth_simulated"] = _is_simulated(info["reldepth"])
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(runjson, {**meta, "status": "running"})

    for tmp in (out / "tasks").rglob(".*.tmp") if (out / "tasks").is_dir() else []:
        tmp.unlink()  # left by a kill in the middle of an atomic write; never read
    todo = [t for t in tasks if not _task_done(out, t)]
    done_before = len(tasks) - len(todo)
    if done_before and log:
        log(f"resuming: {done_before} of {len(tasks)} tasks already finished in {out}")
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), initial=done_before, unit="task", desc="confbench run", dynamic_ncols=True)
    try:
        for task, result in executor.map_unordered(run_task, todo):
            _write_task(out, task, result)
            if bar:
                bar.set_postfix_str(task.key[-40:])
                bar.update(1)
    finally:
        if bar:
            bar.close()
    summarize(out, memory_budget=memory_budget)
    meta["warnings"] = _prior_warnings(out)
    meta["status"] = "complete"
    meta["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    atomic_write_json(runjson, meta)
    return out


def _is_simulated(spec) -> bool:
    if spec in (None, "none"):
        return False
    if spec == "simulated":
        return True
    return isinstance(spec, dict) and spec.get("type") == "simulated"


# --------------------------------------------------------------------------- aggregation

PER_FRAME_COLUMNS = ["dataset", "input", "frame", "method", "family", "status", "reason", "height", "width",
                     "n_gt", "n_eval", "coverage", "input_epe", "input_bad3", "input_d1", "auc", "opt_auc",
                     "ratio", "time_ms", "ms_per_mp", "host"]
SUMMARY_COLUMNS = ["dataset", "input", "method", "family", "n_frames", "n_skipped", "n_pixels", "coverage",
                   "input_epe", "input_bad3", "input_d1", "auc", "opt_auc", "ratio", "ms_per_mp"]


def load_task_results(out: Path) -> List[Dict[str, Any]]:
    files = sorted((out / "tasks").rglob("*.json"))
    res = []
    for f in files:
        d = json.loads(f.read_text())
        d["_path"] = str(f)
        res.append(d)
    return res


def summarize(out, memory_budget: Optional[int] = None) -> None:
    """(Re)build per_frame.csv, summary.csv and curves.npz from the task files.

    Pooled curves are built one (dataset, input, method) at a time by a
    :class:`~confbench.metrics.pooling.CurveAccumulator` holding at most
    ``memory_budget`` bytes of pixels (None: its default) and spilling the rest."""
    import pandas as pd

    from .metrics.pooling import CurveAccumulator
    from .metrics.protocol import Protocol

    out = Path(out)
    meta = json.loads((out / "run.json").read_text())
    protocol = Protocol.from_dict(meta["protocol"])
    cols = PER_FRAME_COLUMNS + (["d1_auc", "d1_opt_auc"] if protocol.d1_auc else [])
    # stream the task files, keeping per task only what the aggregation needs (rows as tuples,
    # per-frame curves only for per-image pooling), so memory grows slowly with the task count
    results, row_tuples = [], []
    keep_curves = protocol.pooling != "pooled"
    for f in sorted((out / "tasks").rglob("*.json")):
        d = json.loads(f.read_text())
        row_tuples.extend(tuple(r.get(c, np.nan) for c in cols) for r in d["rows"])
        results.append({"key": d["key"], "_path": str(f), "pixels_file": d.get("pixels_file"),
                        "status": {r["method"]: r.get("status") for r in d["rows"]},
                        "curves": d.get("curves", {}) if keep_curves else {}})
        del d
    pf = pd.DataFrame(row_tuples, columns=cols)
    del row_tuples
    pf = pf.sort_values(["dataset", "input", "frame", "method"], kind="mergesort")
    atomic_write_text(out / "per_frame.csv", pf.to_csv(index=False, float_format="%.10g", lineterminator="\n"))

    summary, curves = [], {}
    groups = {}
    for d in results:
        ds, inp, _ = d["key"].split("|", 2)
        groups.setdefault((ds, inp), []).append(d)
    for (ds, inp), items in sorted(groups.items()):
        items.sort(key=lambda d: d["key"])
        sub = pf[(pf.dataset == ds) & (pf.input == inp)]
        methods = list(dict.fromkeys(sub.method))
        frame_ok = sub[(sub.method == OPTIMAL) & (sub.status == "ok")]
        n_eval = frame_ok.n_eval.sum()
        if protocol.pooling == "pooled" and n_eval > 0:
            w = frame_ok.n_eval / n_eval
            epe, bad3, d1 = (float((frame_ok[c] * w).sum()) for c in ("input_epe", "input_bad3", "input_d1"))
        else:
            epe, bad3, d1 = (float(frame_ok[c].mean()) if len(frame_ok) else np.nan
                             for c in ("input_epe", "input_bad3", "input_d1"))
        cov = float(frame_ok.n_eval.sum() / frame_ok.n_gt.sum()) if len(frame_ok) and frame_ok.n_gt.sum() else np.nan
        opt_auc = np.nan
        for meth in [OPTIMAL] + [m for m in methods if m != OPTIMAL]:
            ms = sub[sub.method == meth]
            ok = ms[ms.status == "ok"]
            if ok.empty and (ms.status == "unavailable").all():
                continue  # the method cannot run on this input at all: not a table entry
            rec = {"dataset": ds, "input": inp, "method": meth,
                   "family": ok.family.iloc[0] if len(ok) else (ms.family.dropna().iloc[0] if ms.family.notna().any() else ""),
                   "n_frames": int(len(ok)), "n_skipped": int(len(ms) - len(ok)), "n_pixels": int(ok.n_eval.sum()),
                   "coverage": cov, "input_epe": epe, "input_bad3": bad3, "input_d1": d1}
            if ok.empty:
                rec.update(auc=np.nan, opt_auc=np.nan, ratio=np.nan, ms_per_mp=np.nan)
                summary.append(rec)
                continue
            if protocol.pooling == "pooled":
                acc = (CurveAccumulator(protocol) if memory_budget is None
                       else CurveAccumulator(protocol, memory_budget=memory_budget))
                for d in items:
                    if not d.get("pixels_file"):
                        continue
                    if d["status"].get(meth) != "ok":
                        continue
                    with np.load(Path(d["_path"]).parent / d["pixels_file"]) as z:
                        g = z["gt"] if "gt" in z.files else None
                        if meth == OPTIMAL:
                            acc.add(z["err"], None, gt=g)
                        else:
                            acc.add(z["err"], z["conf/" + meth], gt=g)
                r = acc.result()
                acc.close()
                auc, curve = float(r["auc"]), np.asarray(r["curve"], dtype=np.float64)
                if protocol.d1_auc and r.get("d1_auc") is not None:
                    rec["d1_auc"] = float(r["d1_auc"]) if meth != OPTIMAL else float(r["d1_opt_auc"])
                    rec["d1_opt_auc"] = float(r["d1_opt_auc"])
            else:
                auc = float(ok.auc.mean())
                if protocol.d1_auc and "d1_auc" in ok:
                    rec["d1_auc"], rec["d1_opt_auc"] = float(ok.d1_auc.mean()), float(ok.d1_opt_auc.mean())
                cs = [np.asarray(d["curves"][meth]) for d in items if meth in d.get("curves", {})]
                curve = np.mean(cs, axis=0)
            if meth == OPTIMAL:
                opt_auc = auc
            rec.update(auc=auc, opt_auc=opt_auc, ratio=auc / opt_auc if opt_auc and np.isfinite(opt_auc) else np.nan,
                       ms_per_mp=float(ok.ms_per_mp.median()) if meth != OPTIMAL else np.nan)
            curves[f"{ds}|{inp}|{meth}"] = curve
            summary.append(rec)
    cols = SUMMARY_COLUMNS + (["d1_auc", "d1_opt_auc"] if protocol.d1_auc else [])
    sm = pd.DataFrame(summary, columns=cols)
    atomic_write_text(out / "summary.csv", sm.to_csv(index=False, float_format="%.10g", lineterminator="\n"))
    from .metrics.roc import density_grid

    curves["__densities__"] = np.asarray(density_grid(protocol.density_steps), dtype=np.float64)
    atomic_write_with(out / "curves.npz", lambda b: np.savez(b, **curves))


def read_results(out) -> Tuple[dict, "pd.DataFrame", "pd.DataFrame", Dict[str, np.ndarray]]:
    """Load a results folder: (run.json, per_frame, summary, curves). Errors name the missing file."""
    import pandas as pd

    out = Path(out)
    need = ["run.json", "per_frame.csv", "summary.csv", "curves.npz"]
    for n in need:
        if not (out / n).exists():
            raise ConfigError(f"{out}: not a complete confbench results folder ({n} missing); "
                              f"rerun 'confbench run --out {out}' to resume it")
    meta = json.loads((out / "run.json").read_text())
    pf = pd.read_csv(out / "per_frame.csv", keep_default_na=False, na_values=[""])
    sm = pd.read_csv(out / "summary.csv", keep_default_na=False, na_values=[""])
    with np.load(out / "curves.npz") as z:
        curves = {k: z[k] for k in z.files}
    return meta, pf, sm, curves
