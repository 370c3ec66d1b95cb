"""``run``: plan, say what is recomputed and why, execute what is not current, store, summarize."""
from __future__ import annotations

import pickle
import subprocess
import time
from contextlib import closing
from pathlib import Path
from typing import Callable, Optional

from .. import __version__
from ..config import RunConfig
from ..errors import ConfbenchError, ConfigError
from ..results.folder import read_task, remove_temp_files, write_run_json, write_task
from ..results.outcome import OutcomeBuilder
from ..results.records import RESULTS_FORMAT, RunOutcome
from .plan import Plan, make_plan
from .resume import mark_todo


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


def run(cfg: RunConfig, out, *, check: bool = True, **kwargs) -> Path:
    """Run (or resume) the benchmark described by ``cfg`` into folder ``out``; returns ``out``
    (keyword arguments: :func:`run_benchmark`; the outcome is in run.json). A run that did not
    succeed (what makes ``confbench run`` exit 1: a failed method without ``keep_going``, a lost
    task without ``skip_missing``) raises :class:`~confbench.errors.RunFailedError` naming the
    problem; its ``out`` keeps every finished result. ``check=False`` returns the folder anyway."""
    from ..errors import RunFailedError

    outcome = run_benchmark(cfg, out, **kwargs)
    problem = outcome.error(out) if check else None
    if problem:
        raise RunFailedError(problem, Path(out))
    return Path(out)


def _summarize_on(executor, out, progress: bool, n_boot: int) -> None:
    """summarize, as a Dask job on the same scheduler (or a local cluster of as many workers) when
    the tasks ran on Dask, else in this process."""
    from ..results.summarize import summarize

    if getattr(executor, "name", "serial") != "dask":
        summarize(out, progress=progress, n_boot=n_boot)
        return
    with executor.summary_pool() as pool:  # the cluster the tasks ran on, closed at the end
        summarize(out, progress=progress, n_boot=n_boot, pool=pool)


def run_benchmark(cfg: RunConfig, out, *, executor=None, progress: bool = True, force: bool = False,
                  on_planned: Optional[Callable] = None, log=print) -> RunOutcome:
    """Run (or resume) the benchmark described by ``cfg`` into folder ``out``; returns its
    :class:`~confbench.results.records.RunOutcome` (also stored in run.json).

    Results already stored under the same key are reused (resume, or adding a method to a
    finished run); everything else is computed, and ``log`` says how many and why."""
    from ..executors import SerialExecutor
    from ..metrics.protocol import get_protocol
    from .execute import run_task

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
    reasons = mark_todo(plan, out, force)
    todo = [t for t in plan.tasks if t.todo]
    n_pairs = sum(len(t.todo) for t in todo)
    total = sum(len(t.methods) for t in plan.tasks)
    if log and len(todo) < len(plan.tasks):
        log(f"resuming: {len(plan.tasks) - len(todo)} of {len(plan.tasks)} tasks already finished in {out}")
    if log and total and n_pairs < total:
        log(f"reusing {total - n_pairs} of {total} stored (frame, input, method) results")
    if log and reasons and (n_pairs < total or set(reasons) - {"new"}):  # resuming, or stale results: say why
        log(f"{len(todo)} task(s) to compute ({n_pairs} method results): " +
            ", ".join(f"{n} {why}" for why, n in reasons.most_common()))
    meta = _run_meta(cfg, plan, protocol, executor)
    meta["input_sources"] = _input_sources(plan)
    write_run_json(out, {**meta, "status": "running"})
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(plan.tasks), initial=len(plan.tasks) - len(todo), unit="task",
                   desc="confbench run", dynamic_ncols=True, disable=None)  # a bar on a terminal only
    computed = {}
    try:
        try:
            # closing(): on Ctrl-C or an error here the executor stops its workers now, not when
            # the generator is garbage-collected
            with closing(executor.map_unordered(run_task, todo)) as results:
                _store(out, results, computed, bar)
        finally:
            if bar:
                bar.close()
        _summarize_on(executor, out, progress, cfg.n_boot)
        if cfg.save_confidence:
            from .confmaps import write_manifest

            write_manifest(cfg.save_confidence)
    finally:
        if hasattr(executor, "close"):  # a cluster kept for pooling ends with the run, whatever happened
            executor.close()
    outcome = _outcome(out, plan, cfg, computed)
    meta.update(outcome.to_json())
    meta["status"] = "complete"
    meta["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    write_run_json(out, meta)
    return outcome


def _store(out: Path, results, computed: dict, bar) -> None:
    """Write each task's results as it arrives (finished work survives an interrupted run)."""
    for task, result in results:
        write_task(out, task.relpath(), result)
        computed[task.relpath()] = result.without_arrays()
        if bar:
            bar.set_postfix_str(task.key[-40:])
            bar.update(1)


def _run_meta(cfg: RunConfig, plan: Plan, protocol, executor) -> dict:
    """run.json's description of the run (everything but its outcome)."""
    from ..timing import machine_info

    return {
        "format": RESULTS_FORMAT, "tool": "confbench", "confbench_version": __version__,
        "fingerprint": cfg.fingerprint(), "config": cfg.to_dict(), "protocol": protocol.to_dict(),
        "protocol_text": protocol.describe(), "reldepth": plan.reldepth, "frames": plan.frames,
        "dataset_problems": plan.dataset_problems, "missing_inputs": plan.missing_inputs,
        "inputs": cfg.inputs, "executor": executor.describe(), "git": git_revision(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "notes": cfg.notes + plan.notes, "overrides": cfg.overrides + plan.overrides,
        "methods": {m.label: {**m.record, "bound_input": m.bound_input} for m in plan.methods},
        "method_order": [m.label for m in plan.methods],
        "manifest": [{"dir": t.relpath(), "dataset": t.dataset, "input": t.input_name, "frame": t.frame.frame_id,
                      "methods": [m.label for m in t.methods]} for t in plan.tasks],
        "machine": machine_info(),
        "timing": timing_record(cfg.warmup, cfg.repeats, cfg.isolate_timing),
        "reldepth_simulated": is_simulated(plan.reldepth),
        "kernels": _kernel_records(plan),
    }


def timing_record(warmup: int, repeats: int, isolate: bool = True) -> dict:
    """How the run timed its methods (run.json ``timing``; Table III's title and footer say it)."""
    from ..timing import GATE

    first = ("compiles, cache loads, onnxruntime session creation and the first touch of fresh buffers: "
             f"{warmup} untimed warm-up call(s) per (process, method, parameters, frame size) before the timed ones"
             if warmup > 0 else "NOTHING: warm-up 0, so each process's first call of a method at a frame size "
             "(compile, session creation, first touch) is in its time; pass --warmup 1 for times to cite")
    return {"warmup": warmup, "repeats": repeats, "statistic": "median of repeats",
            "excludes": "file I/O, input matching, relative-depth inference",
            "first_calls_excluded": first,
            "isolation": GATE.describe() if isolate else ("NOT isolated (--no-timing-isolation): other tasks may "
                                                          "have computed beside a timed call"),
            "spread": "per frame: time_min_ms / time_max_ms over the repeats; Table III: min-max of ms/MP over frames"}


def _kernel_records(plan: Plan) -> dict:
    """Which exact backend (and ISA) each DDCV method runs on this host (outputs are bitwise the
    same on every backend; recorded as a convention of the run)."""
    from ..methods.ddcv import backend_record

    out = {}
    for m in plan.methods:
        name = m.record.get("name")
        if name in ("ddcv", "ddcv-ref"):
            try:
                out[m.label] = backend_record(name, dict(m.method.params))
            except ConfbenchError as exc:
                out[m.label] = {"error": str(exc)}
    return out


def _input_sources(plan: Plan) -> dict:
    from .sources import get_source

    out = {}
    for t in plan.tasks:
        if t.input_name not in out:
            try:
                out[t.input_name] = get_source(t.input_spec).describe()
            except ConfbenchError as exc:
                out[t.input_name] = {"name": t.input_name, "error": str(exc)}
    return out


def _outcome(out: Path, plan: Plan, cfg: RunConfig, computed: dict) -> RunOutcome:
    """The run's outcome from the records of every planned task: those computed now, the others
    as stored (reused results carry their warnings too)."""
    builder = OutcomeBuilder(explicit_methods=not cfg.methods_auto and bool(cfg.methods))
    for t in plan.tasks:
        labels = [m.label for m in t.methods]
        res = computed.get(t.relpath())
        if res is not None and set(res.methods) >= set(labels):
            frame, methods = res.frame, res.methods
        else:
            frame, methods = read_task(out, t.relpath(), labels)
        builder.add(t.dataset, t.input_name, t.frame.frame_id, frame, methods)
    skip = bool(cfg.skip_missing or any(d.skip_missing for d in cfg.datasets))
    return builder.finish(cfg.overrides + plan.overrides, keep_going=bool(cfg.keep_going), skip_missing=skip)


def is_simulated(spec) -> bool:
    """Whether a relative-depth spec is the prior simulated from ground truth."""
    if spec in (None, "none"):
        return False
    if spec == "simulated":
        return True
    return isinstance(spec, dict) and spec.get("type") == "simulated"


__all__ = ["run", "run_benchmark", "git_revision"]
