"""Execution of one task: load the frame, get the input maps, run each method, evaluate.

The data flow of one frame (the only evaluation path, the one the protocol tests exercise)::

    frame.load_gt / load_masks                  GT (px, NaN unknown) and masks
    source.provide(frame, cache, needs=...)     input disparity (+ right view, stack, cost volume, aux)
    sanity.scale_problem                        refuse a disparity whose scale disagrees with the GT
    metrics.protocol.select_pixels              evaluated pixels (GT rules, mask, holes) and errors
    timing.time_call(method)                    the confidence map and its time
    metrics.protocol.select_pixels(conf=...)    the confidence at the same pixels (non-finite lowest)
    metrics.pooling.frame_result                per-frame AUC, optimum, curves

:func:`run_task` returns a :class:`~confbench.results.records.TaskResult` and never raises on
expected problems: a frame that cannot be evaluated gives rows
with status ``skipped`` (or ``empty``), a method that raises gives status ``failed`` with the
error (the run then exits non-zero unless ``--keep-going``), a method whose inputs are missing
``unavailable``.
"""
from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Dict, Optional

import numpy as np

from ..errors import ConfbenchError, InputError, MissingInputError
from ..frame import Inputs
from ..results.records import OPTIMAL, FrameResult, MethodResult, TaskResult, curve_results, scalar_results
from .plan import Task
from .sources import get_prior, get_source

#: warm-up is paid once per (process, method label, parameters, frame size): the timed calls then
#: exclude compiles, cache loads, session creation and the first touch of buffers of that size
_WARM: set = set()


def prior_disparity_spearman(rel: np.ndarray, disp: np.ndarray, max_pixels: int = 200_000) -> Optional[float]:
    """Spearman rank correlation of a relative-depth prior (larger = closer) with a disparity map
    (larger = closer) on the pixels where both are finite; None with fewer than 100 such pixels or a
    constant map. A negative value suggests a prior of the wrong orientation. At most
    ``max_pixels`` pixels are used (a regular subsample, deterministic)."""
    from ..metrics.ranks import average_ranks

    both = np.flatnonzero(np.isfinite(rel) & np.isfinite(disp))
    if both.size < 100:
        return None
    if both.size > max_pixels:
        both = both[:: -(-both.size // max_pixels)]
    a, b = average_ranks(rel.ravel()[both]), average_ranks(disp.ravel()[both])
    a -= a.mean()
    b -= b.mean()
    den = float(np.sqrt((a * a).sum() * (b * b).sum()))
    return float((a * b).sum() / den) if den > 0 else None


class _Stop(Exception):
    """A task that cannot be evaluated: every planned row gets ``status`` and ``reason``."""

    def __init__(self, reason: str, status: str = "skipped"):
        super().__init__(reason)
        self.reason, self.status = reason, status


def _stopped(task: Task, todo, base: dict, meta: dict, stop: _Stop) -> TaskResult:
    row = {**base, "status": stop.status, "reason": stop.reason}
    frame = FrameResult(key=task.frame_key, task=task.key, parts=task.key_parts["frame"], meta=meta,
                        row={**row, "method": OPTIMAL, "family": "optimal"})
    methods = {mp.label: MethodResult(label=mp.label, key=task.method_keys[mp.label], parts=task.key_parts.get(mp.label),
                                      row={**row, "method": mp.label, "family": mp.method.family}) for mp in todo}
    return TaskResult(frame, methods)


def run_task(task: Task) -> TaskResult:
    """Evaluate the methods ``task.todo`` (and the optimum) on one (dataset, frame, input)."""
    todo = [m for m in task.methods if m.label in task.todo]
    base = {"dataset": task.dataset, "input": task.input_name, "frame": task.frame.frame_id}
    meta = {"host": platform.node(), "pid": os.getpid()}
    import contextlib

    from ..timing import GATE

    try:   # no other task's method is timed while this one computes
        with GATE.computing() if task.isolate_timing else contextlib.nullcontext():
            return _evaluate(task, todo, base, meta)
    except _Stop as stop:
        return _stopped(task, todo, base, meta, stop)


def _load_input(task: Task, needs: set, meta: dict):
    """GT, masks and the input's maps of the task's frame; problems raise :class:`_Stop`."""
    from .sanity import scale_problem, sign_problem

    frame = task.frame
    cache = Path(task.cache_dir) if task.cache_dir else None
    try:
        gt = frame.load_gt()
        masks = frame.load_masks(gt)
        source = get_source(task.input_spec)
        maps = source.provide(frame, cache / "inputs" if cache else None, needs=frozenset(needs))
    except ConfbenchError as exc:
        raise _Stop(f"{type(exc).__name__}: {exc}") from None
    disp = maps.disparity
    meta["input"] = source.describe()
    meta["input_files"] = dict(maps.files)
    if disp.shape != gt.shape:
        raise _Stop(f"InputError: input '{task.input_name}' disparity is {disp.shape[0]}x{disp.shape[1]} "
                    f"but the GT of {frame.frame_id} is {gt.shape[0]}x{gt.shape[1]}")
    if task.protocol_obj.mask not in masks:
        raise _Stop(f"mask '{task.protocol_obj.mask}' not available for this frame (has {sorted(masks)})")
    where = f"input '{task.input_name}' on {task.dataset}/{frame.frame_id}"
    share = float(maps.checks.get("negative_share", 0.0))
    problem = sign_problem(share, maps.files.get("disparity") or where) or \
        scale_problem(disp, gt, what=where, fmt=task.input_spec.get("fmt", "auto"),
                      scale=task.input_spec.get("scale", 1.0), path=maps.files.get("disparity"))
    if share > 0:
        meta["negative_share"] = share
    if problem is not None:
        if task.sanity_check:
            raise _Stop(f"InputError: {problem}", status="failed")
        meta["scale_warning"] = problem.split(": ", 1)[-1].split(";")[0]
    return gt, masks, maps


def _evaluate(task: Task, todo, base: dict, meta: dict) -> TaskResult:
    from ..metrics.disparity import error_figures
    from ..metrics.pooling import frame_result
    from ..metrics.protocol import select_pixels
    from ..results.store import frame_payload

    protocol = task.protocol_obj
    needs = set().union(*(m.needs for m in todo)) if todo else set()
    gt, masks, maps = _load_input(task, needs, meta)
    disp = maps.disparity
    sel0 = select_pixels(gt, masks, disp, None, protocol)
    h, w = disp.shape
    n_eval = int(sel0.valid.sum())
    common = {**base, "height": h, "width": w, "n_gt": sel0.n_gt, "n_eval": n_eval,
              "coverage": sel0.coverage if sel0.n_gt else 0.0,  # the raw input's share of the GT pixels
              "input_file": _short(maps.files.get("disparity"))}
    if n_eval == 0:
        raise _Stop("no valid pixel to evaluate (empty mask)" if sel0.n_gt == 0 else
                    "the input disparity covers none of the valid GT pixels", status="empty")
    errs = error_figures(sel0.err, sel0.gt)  # the input's quality on exactly the evaluated pixels
    common.update({"input_epe": errs["epe"], "input_bad3": errs["bad3"], "input_d1": errs["d1"]})
    inputs = Inputs(disparity=disp, right_disparity=maps.right_disparity, stack=maps.stack,
                    cost_volume=maps.cost_volume, right_cost_volume=maps.right_cost_volume,
                    aux=dict(maps.aux), frame_id=task.frame.frame_id, dataset=task.dataset,
                    input_name=task.input_name, ndisp=task.frame.ndisp, frame=task.frame)
    problems = _load_extras(task, inputs, needs, gt, meta)
    opt = frame_result(sel0.err, None, protocol, gt=sel0.gt)
    frame = FrameResult(key=task.frame_key, task=task.key, parts=task.key_parts["frame"], meta=meta,
                        row={**common, "method": OPTIMAL, "family": "optimal", "status": "ok", "reason": "",
                             **scalar_results(opt), "auc": opt.get("opt_auc")},
                        curves={"curve": np.asarray(opt["opt_curve"], np.float64).tolist()},
                        payload=frame_payload(sel0.err, sel0.gt, protocol, task.store))
    result = TaskResult(frame)
    conf_maps = {}
    before = set(inputs.extra)
    shares = _run_batches(task, todo, inputs)
    saved = []
    for mp in todo:
        res, conf = _run_method(task, mp, inputs, problems, common, gt, masks, sel0, shares.get(mp.label))
        result.methods[mp.label] = res
        if task.save_confidence and conf is not None:
            saved.append(_save_confidence(task, mp, conf))
        if task.save_maps and conf is not None:
            conf_maps["conf/" + mp.label] = conf.astype(np.float16) if np.all(np.isfinite(conf)) else conf
    for k in set(inputs.extra) - before:  # what the batches stored (the fused cost-curve statistics)
        del inputs.extra[k]
    if saved:
        from .confmaps import write_task_part

        write_task_part(task.save_confidence, task.relpath(), saved)
    if task.save_maps:
        result.maps = {"disparity": disp, "gt": gt, "valid": sel0.valid,
                       **({"reldepth": inputs.reldepth} if inputs.reldepth is not None else {}), **conf_maps}
    return result


def _save_confidence(task: Task, mp, conf) -> dict:
    """Write one method's map (oriented higher = more confident) for ``--save-confidence``."""
    from .confmaps import map_path, write_map

    spec = task.save_confidence
    path = map_path(spec, task.dataset, task.input_name, mp.label, task.frame.frame_id)
    rng = write_map(path, conf if mp.method.higher_is_better else -conf, spec["fmt"])
    return {"dataset": task.dataset, "input": task.input_name, "method": mp.label, "frame": task.frame.frame_id,
            "file": path.relative_to(spec["dir"]).as_posix(), "format": spec["fmt"], **rng}


def _run_batches(task: Task, todo, inputs: Inputs) -> Dict[str, dict]:
    """Run each ``batch`` hook shared by two or more runnable methods of the task once (e.g. the
    fused pass over the cost volume); returns per method label its equal share of the hook's time
    (wall and CPU, ms). A hook that raises is ignored: its methods then compute alone and report
    their own errors."""
    from ..timing import GATE, time_call

    groups: Dict[object, list] = {}
    for mp in todo:
        hook = mp.method.record.batch
        if hook is not None and not set(mp.method.needs) - inputs.available():
            groups.setdefault(hook, []).append(mp)
    shares: Dict[str, dict] = {}
    for hook, mps in groups.items():
        if len(mps) < 2:
            continue
        wkey = ("batch", getattr(hook, "__qualname__", repr(hook)), inputs.disparity.shape)
        try:
            _, t = time_call(lambda: hook(inputs, [mp.method for mp in mps]),
                             warmup=0 if wkey in _WARM else min(max(task.warmup, 0), 1), repeats=1,
                             exclusive=GATE.timing if task.isolate_timing else None)
        except Exception:  # the methods run alone and say what is wrong
            continue
        _WARM.add(wkey)
        for mp in mps:
            shares[mp.label] = {"wall": t["median_s"] * 1e3 / len(mps), "cpu": t["cpu_median_s"] * 1e3 / len(mps),
                                "min": t["min_s"] * 1e3 / len(mps), "max": t["max_s"] * 1e3 / len(mps),
                                "n": len(mps)}
    return shares


def _run_method(task: Task, mp, inputs: Inputs, problems: dict, common: dict, gt, masks, sel0,
                share: Optional[dict] = None):
    """One method on the task's frame: its record and its raw confidence map (None if not run).
    ``share``: its part of a batch hook's time (:func:`_run_batches`), added to its own time."""
    from ..isolation import IsolatedMethodDied, IsolatedMethodError, call_isolated
    from ..metrics.pooling import frame_result
    from ..metrics.protocol import select_pixels
    from ..results.store import method_payload
    from ..timing import GATE, time_call

    m = mp.method
    row = {**common, "method": mp.label, "family": m.family,
           "optional_used": ",".join(sorted(set(m.optional_needs) & inputs.available()))}
    res = MethodResult(label=mp.label, key=task.method_keys[mp.label], parts=task.key_parts.get(mp.label), row=row)
    missing = sorted(set(m.needs) - inputs.available())
    if missing:
        why = problems.get(missing[0], "not provided by this input/dataset")
        row.update(status="unavailable", reason=f"needs '{missing[0]}': {why}")
        return res, None
    wkey = (mp.label, repr(sorted(m.params.items())), inputs.disparity.shape)
    warmup, exclusive = (0 if wkey in _WARM else max(task.warmup, 0)), (GATE.timing if task.isolate_timing else None)
    try:
        if m.record.crash_isolated:  # in a child process: its death fails this method here, not the run
            # the child decides about warm-ups (a fresh one after a crash is cold again)
            conf, t = call_isolated(m, inputs, max(task.warmup, 0), max(task.repeats, 1), exclusive, warm_key=wkey)
        else:
            conf, t = time_call(lambda: m(inputs), warmup=warmup, repeats=max(task.repeats, 1), exclusive=exclusive)
    except MissingInputError as exc:
        row.update(status="unavailable", reason=str(exc))
        return res, None
    except (IsolatedMethodError, IsolatedMethodDied) as exc:  # the child's error (type: message) or its death
        row.update(status="failed", reason=str(exc)[:400])
        return res, None
    except Exception as exc:  # a method (or a plugin) that raises: counted, reported, never a traceback
        row.update(status="failed", reason=f"{type(exc).__name__}: {str(exc)[:400]}")
        return res, None
    _WARM.add(wkey)
    oriented = conf if m.higher_is_better else -conf
    sel = select_pixels(gt, masks, inputs.disparity, oriented, task.protocol_obj)
    fr = frame_result(sel.err, sel.conf, task.protocol_obj, gt=sel0.gt)
    mpx = inputs.disparity.size / 1e6
    extra = share or {"wall": 0.0, "cpu": 0.0, "min": 0.0, "max": 0.0}
    wall = t["median_s"] * 1e3 + extra["wall"]
    row.update(status="ok", reason="", **scalar_results(fr), time_ms=wall,
               cpu_ms=t["cpu_median_s"] * 1e3 + extra["cpu"], ms_per_mp=wall / mpx,
               time_min_ms=t["min_s"] * 1e3 + extra["min"], time_max_ms=t["max_s"] * 1e3 + extra["max"])
    if share is not None:
        row.update(shared_ms=share["wall"], shared_with=share["n"])
    res.curves = curve_results(fr)
    res.payload = method_payload(sel.conf, sel0.err, sel0.gt, task.protocol_obj, task.store)
    return res, conf


def _short(path) -> str:
    """A file read, named without the machine's folders: its last three path components."""
    if not path:
        return ""
    return "/".join(Path(path).parts[-3:])


def _load_extras(task: Task, inputs: Inputs, needs: set, gt, meta: dict) -> Dict[str, str]:
    """Images and the prior, loaded only when some method needs them; problems by need name."""
    frame = task.frame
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
            prior = get_prior(task.reldepth)
            cache = Path(task.cache_dir) / "reldepth" if task.cache_dir else None
            rel = prior.provide(frame, inputs.left_image, gt, cache_dir=cache)
            if rel.shape != inputs.shape:
                raise InputError(f"relative depth for {frame.frame_id} is {rel.shape}, disparity is {inputs.shape}")
            inputs.reldepth = rel
            meta["reldepth"] = prior.describe()
            meta["prior_spearman"] = prior_disparity_spearman(rel, inputs.disparity)
        except ConfbenchError as exc:
            problems["reldepth"] = str(exc)
    elif "reldepth" in needs and task.reldepth in (None, "none"):
        problems["reldepth"] = "no relative-depth prior configured (--reldepth none)"
    return problems
