"""``run``: plan, say what is recomputed and why, execute what is not current, store, summarize."""
from __future__ import annotations

import json
import pickle
import subprocess
import time
from collections import Counter
from pathlib import Path
from typing import Callable, Optional

from .. import __version__
from ..config import RunConfig
from ..errors import ConfbenchError, ConfigError
from .plan import OPTIMAL, RESULTS_FORMAT, Plan, make_plan
from .results import (FRAME_FILE, is_current, method_file, remove_temp_files, stale_reason, stored, task_dir,
                      write_run_json, write_task)


def git_revision() -> Optional[str]:
    """The git commit of the confbench checkout (``+dirty`` with uncommitted changes), or None."""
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


def _prepare_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a folder; choose another results folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".confbench-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"cannot write the results folder {out}: {exc.strerror or exc}; choose another --out") from None


def _mark_todo(plan: Plan, out: Path, force: bool):
    """Set each task's ``todo`` (labels whose stored result is not current) and count why."""
    reasons: Counter = Counter()
    for t in plan.tasks:
        if force:
            t.todo = [m.label for m in t.methods]
            continue
        frec, mrecs = stored(out, t)
        folder = task_dir(out, t)
        frame_ok = is_current(frec, t.frame_key, folder)
        t.todo = []
        for m in t.methods:
            rec = mrecs[m.label]
            if frame_ok and is_current(rec, t.method_keys[m.label], folder):
                continue
            t.todo.append(m.label)
            if rec is None and frec is None:
                reasons["new"] += 1
            elif rec is None:
                reasons["method added"] += 1
            elif rec.get("row", {}).get("status") in ("failed", "skipped"):
                reasons[f"previous attempt {rec['row']['status']}"] += 1
            elif not frame_ok and frec is not None and frec.get("key") != t.frame_key:
                reasons[stale_reason({"frame": frec.get("parts")}, {"frame": t.key_parts["frame"]})] += 1
            else:
                reasons[stale_reason(rec.get("parts"), t.key_parts[m.label])] += 1
        if not t.todo and not frame_ok:
            t.todo = [m.label for m in t.methods]  # e.g. a task with no methods whose frame changed
            reasons[stale_reason({"frame": (frec or {}).get("parts")}, {"frame": t.key_parts["frame"]})
                    if frec else "new"] += 1
        if not t.methods and not frame_ok:
            reasons["new" if frec is None else "frame changed"] += 1
    return reasons


def check_picklable(plan: Plan, executor) -> None:
    """Methods must reach process / Dask workers: refuse a method defined where workers cannot
    import it (a local function, a lambda) before any work, naming it and the fix."""
    if getattr(executor, "name", "serial") == "serial":
        return
    for m in plan.methods:
        try:
            pickle.loads(pickle.dumps(m.method))
        except Exception as exc:
            raise ConfigError(f"method '{m.label}' ({m.method.record.module}.{getattr(m.method.func, '__qualname__', '?')}) "
                              f"cannot be sent to {executor.name} workers ({type(exc).__name__}: {exc}); define it "
                              f"at module level of an importable module (or a plugin: entry point "
                              f"confbench.methods), or use --executor serial") from None


def run(cfg: RunConfig, out, *, executor=None, progress: bool = True, force: bool = False,
        on_planned: Optional[Callable] = None, log=print, memory_budget: Optional[int] = None) -> Path:
    """Run (or resume) the benchmark described by ``cfg`` into folder ``out``; returns ``out``.

    Results already stored under the same key are reused (resume, or adding a method to a
    finished run); everything else is computed, and ``log`` says how many and why."""
    from ..executors import SerialExecutor
    from ..metrics.protocol import get_protocol
    from ..timing import machine_info
    from .execute import run_task
    from .summarize import summarize

    out = Path(out)
    protocol = get_protocol(cfg.protocol)
    cache = cfg.cache_dir or str(out / "cache")
    plan = make_plan(cfg, protocol, cache)
    executor = executor or SerialExecutor()
    check_picklable(plan, executor)
    if on_planned is not None:
        on_planned(plan)  # e.g. the CLI's notes, printed only once the configuration is valid
    _prepare_out(out)
    if remove_temp_files(out) and log:
        log("removed temporary files left by an interrupted write")
    reasons = _mark_todo(plan, out, force)
    todo = [t for t in plan.tasks if t.todo]
    n_pairs = sum(len(t.todo) for t in todo)
    total = sum(len(t.methods) for t in plan.tasks)
    if log and len(todo) < len(plan.tasks):
        log(f"resuming: {len(plan.tasks) - len(todo)} of {len(plan.tasks)} tasks already finished in {out}")
    if log and total and n_pairs < total:
        log(f"reusing {total - n_pairs} of {total} stored (frame, input, method) results")
    if log and reasons and n_pairs < total:
        log(f"{len(todo)} task(s) to compute ({n_pairs} method results): " +
            ", ".join(f"{n} {why}" for why, n in reasons.most_common()))
    meta = {
        "format": RESULTS_FORMAT, "tool": "confbench", "confbench_version": __version__,
        "fingerprint": cfg.fingerprint(), "config": cfg.to_dict(), "protocol": protocol.to_dict(),
        "protocol_text": protocol.describe(), "reldepth": plan.reldepth, "frames": plan.frames,
        "dataset_problems": plan.dataset_problems, "missing_inputs": plan.missing_inputs,
        "inputs": cfg.inputs, "executor": executor.describe(), "git": git_revision(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "notes": plan.notes, "overrides": plan.overrides,
        "methods": {m.label: {**m.record, "bound_input": m.bound_input} for m in plan.methods},
        "method_order": [m.label for m in plan.methods],
        "manifest": [{"dir": t.relpath(), "dataset": t.dataset, "input": t.input_name, "frame": t.frame.frame_id,
                      "methods": [m.label for m in t.methods]} for t in plan.tasks],
        "machine": machine_info(),
        "timing": {"warmup": cfg.warmup, "repeats": cfg.repeats, "statistic": "median of repeats",
                   "excludes": "file I/O, input matching, relative-depth inference"},
        "reldepth_simulated": is_simulated(plan.reldepth),
    }
    meta["input_sources"] = _input_sources(plan)
    write_run_json(out, {**meta, "status": "running"})
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(plan.tasks), initial=len(plan.tasks) - len(todo), unit="task",
                   desc="confbench run", dynamic_ncols=True)
    try:
        for task, result in executor.map_unordered(run_task, todo):
            write_task(out, task, result)
            if bar:
                bar.set_postfix_str(task.key[-40:])
                bar.update(1)
    finally:
        if bar:
            bar.close()
    summarize(out, memory_budget=memory_budget)
    meta.update(_outcome(out, plan, cfg))
    meta["status"] = "complete"
    meta["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    write_run_json(out, meta)
    return out


def _input_sources(plan: Plan) -> dict:
    from .plan import get_source

    out = {}
    for t in plan.tasks:
        if t.input_name not in out:
            try:
                out[t.input_name] = get_source(t.input_spec).describe()
            except ConfbenchError as exc:
                out[t.input_name] = {"name": t.input_name, "error": str(exc)}
    return out


def _outcome(out: Path, plan: Plan, cfg: RunConfig) -> dict:
    """Failures, prior warnings and scale warnings of the stored results, for run.json."""
    import numpy as np

    failures, neg, seen, scale = [], {}, Counter(), []
    for t in plan.tasks:
        d = task_dir(out, t)
        try:
            frec = json.loads((d / FRAME_FILE).read_text())
        except (OSError, ValueError):
            continue
        meta = frec.get("meta", {})
        if meta.get("scale_warning"):
            scale.append(f"input '{t.input_name}' on {t.dataset}/{t.frame.frame_id}: {meta['scale_warning']} "
                         f"(accepted: sanity check off)")
        rho = meta.get("prior_spearman")
        if rho is not None:
            seen[(t.dataset, t.input_name)] += 1
            if rho < 0:
                neg.setdefault((t.dataset, t.input_name), []).append((t.frame.frame_id, rho))
        for label in [m.label for m in t.methods]:
            try:
                row = json.loads((d / method_file(label)).read_text())["row"]
            except (OSError, ValueError, KeyError):
                continue
            if row.get("status") == "failed":
                failures.append(f"{label} on {t.dataset}/{t.input_name}/{t.frame.frame_id}: {row.get('reason', '')}")
        if frec.get("row", {}).get("status") == "failed":
            failures.append(f"input '{t.input_name}' on {t.dataset}/{t.frame.frame_id}: {frec['row'].get('reason', '')}")
    warnings = []
    for (ds, inp), items in sorted(neg.items()):
        med = float(np.median([r for _, r in items]))
        warnings.append(f"the relative-depth prior is anti-correlated with input '{inp}' on {len(items)} of "
                        f"{seen[(ds, inp)]} frame(s) of {ds} (median Spearman {med:.2f}, e.g. frame {items[0][0]}): "
                        f"it must be larger = closer; if the files hold depth, pass --reldepth-orientation "
                        f"farther (or orientation = \"farther\" in the config)")
    return {"failures": failures, "warnings": warnings, "overrides": plan.overrides + scale,
            "keep_going": bool(cfg.keep_going)}


def is_simulated(spec) -> bool:
    """Whether a relative-depth spec is the prior simulated from ground truth."""
    if spec in (None, "none"):
        return False
    if spec == "simulated":
        return True
    return isinstance(spec, dict) and spec.get("type") == "simulated"


__all__ = ["run", "git_revision", "OPTIMAL"]
