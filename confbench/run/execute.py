"""Execution of one task: load the frame, get the input maps, run each method, evaluate.

The data flow of one frame (the only evaluation path, the one the protocol tests exercise)::

    frame.load_gt / load_masks                  GT (px, NaN unknown) and masks
    source.provide(frame, cache, needs=...)     input disparity (+ right view, stack, cost volume, aux)
    sanity.scale_problem                        refuse a disparity whose scale disagrees with the GT
    metrics.protocol.select_pixels              evaluated pixels (GT rules, mask, holes) and errors
    timing.time_call(method)                    the confidence map and its time
    metrics.protocol.select_pixels(conf=...)    the confidence at the same pixels (non-finite lowest)
    metrics.pooling.frame_result                per-frame AUC, optimum, curves

:func:`run_task` never raises on expected problems: a frame that cannot be evaluated gives rows
with status ``skipped`` (or ``empty``), a method that raises gives status ``failed`` with the
error (the run then exits non-zero unless ``--keep-going``), a method whose inputs are missing
``unavailable``.
"""
from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any, Dict, Optional

import numpy as np

from ..errors import ConfbenchError, InputError, MissingInputError
from ..frame import Inputs
from .plan import OPTIMAL, Task, get_prior, get_source

#: warm-up is paid once per (process, method label, parameters)
_WARM: set = set()

#: keys of frame_result / CurveAccumulator.result() that are not result columns
_NOT_COLUMNS = {"n", "skipped"}


def scalar_results(res: Dict[str, Any]) -> Dict[str, float]:
    """The scalar entries of a frame_result / accumulator result (every one becomes a column)."""
    out = {}
    for k, v in res.items():
        if k in _NOT_COLUMNS or isinstance(v, (bool, np.bool_)):
            continue
        if isinstance(v, (int, float, np.integer, np.floating)):
            out[k] = float(v)
        elif v is None and not k.endswith("curve"):
            out[k] = float("nan")
    return out


def curve_results(res: Dict[str, Any]) -> Dict[str, list]:
    """The curves of a result (``curve``, ``opt_curve``, any ``*_curve``) as float lists."""
    return {k: np.asarray(v, dtype=np.float64).tolist() for k, v in res.items()
            if k.endswith("curve") and v is not None}


def prior_disparity_spearman(rel: np.ndarray, disp: np.ndarray, max_pixels: int = 200_000) -> Optional[float]:
    """Spearman rank correlation of a relative-depth prior (larger = closer) with a disparity map
    (larger = closer) on the pixels where both are finite; None with fewer than 100 such pixels or a
    constant map. A negative value suggests a prior of the wrong orientation. At most
    ``max_pixels`` pixels are used (a regular subsample, deterministic)."""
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


def _provide(source, frame, cache, needs):
    import inspect

    if "needs" in inspect.signature(source.provide).parameters:
        return source.provide(frame, cache, needs=frozenset(needs))
    return source.provide(frame, cache)


def run_task(task: Task) -> Dict[str, Any]:
    """Evaluate the methods ``task.todo`` (and the optimum) on one (dataset, frame, input)."""
    from ..metrics.pooling import frame_result
    from ..metrics.protocol import Protocol, select_pixels
    from ..timing import time_call
    from .sanity import scale_problem

    protocol = Protocol.from_dict(task.protocol)
    frame = task.frame
    todo = [m for m in task.methods if m.label in task.todo]
    base = {"dataset": task.dataset, "input": task.input_name, "frame": frame.frame_id}
    out: Dict[str, Any] = {"key": task.key, "frame_key": task.frame_key, "methods": {},
                           "meta": {"host": platform.node(), "pid": os.getpid()}}

    def stop(reason: str, status: str = "skipped"):
        out["optimal"] = {"row": {**base, "method": OPTIMAL, "family": "optimal", "status": status, "reason": reason}}
        for mp in todo:
            out["methods"][mp.label] = {"key": task.method_keys[mp.label],
                                        "row": {**base, "method": mp.label, "family": mp.method.family,
                                                "status": status, "reason": reason}}
        return out

    cache = Path(task.cache_dir) if task.cache_dir else None
    needs = set().union(*(m.needs for m in todo)) if todo else set()
    try:
        gt = frame.load_gt()
        masks = frame.load_masks(gt)
        source = get_source(task.input_spec)
        maps = _provide(source, frame, cache / "inputs" if cache else None, needs)
    except ConfbenchError as exc:
        return stop(f"{type(exc).__name__}: {exc}")
    disp = maps.disparity
    out["meta"]["input"] = source.describe()
    out["meta"]["input_files"] = dict(maps.files)
    if disp.shape != gt.shape:
        return stop(f"InputError: input '{task.input_name}' disparity is {disp.shape[0]}x{disp.shape[1]} "
                    f"but the GT of {frame.frame_id} is {gt.shape[0]}x{gt.shape[1]}")
    if protocol.mask not in masks:
        return stop(f"mask '{protocol.mask}' not available for this frame (has {sorted(masks)})")
    problem = scale_problem(disp, gt, what=f"input '{task.input_name}' on {task.dataset}/{frame.frame_id}",
                            fmt=task.input_spec.get("fmt", "auto"), scale=task.input_spec.get("scale", 1.0),
                            path=maps.files.get("disparity"))
    if problem is not None:
        if task.sanity_check:
            return stop(f"InputError: {problem}", status="failed")
        out["meta"]["scale_warning"] = problem.split(": ", 1)[-1].split(";")[0]
    sel0 = select_pixels(gt, masks, disp, None, protocol)
    h, w = disp.shape
    n_eval = int(sel0.valid.sum())
    common = {**base, "height": h, "width": w, "n_gt": sel0.n_gt, "n_eval": n_eval,
              "coverage": sel0.coverage if sel0.n_gt else 0.0,  # the raw input's share of the GT pixels
              "input_file": _short(maps.files.get("disparity"))}
    if n_eval == 0:
        return stop("no valid pixel to evaluate (empty mask)" if sel0.n_gt == 0 else
                    "the input disparity covers none of the valid GT pixels", status="empty")
    from ..metrics.disparity import error_figures

    errs = error_figures(sel0.err, sel0.gt)  # the input's quality on exactly the evaluated pixels
    common.update({"input_epe": errs["epe"], "input_bad3": errs["bad3"], "input_d1": errs["d1"]})
    gt_vals = sel0.gt

    inputs = Inputs(disparity=disp, right_disparity=maps.right_disparity, stack=maps.stack,
                    cost_volume=maps.cost_volume, right_cost_volume=maps.right_cost_volume,
                    aux=dict(maps.aux), frame_id=frame.frame_id, dataset=task.dataset,
                    input_name=task.input_name, ndisp=frame.ndisp, frame=frame)
    problems = _load_extras(task, inputs, needs, gt, out)

    opt = frame_result(sel0.err, None, protocol, gt=gt_vals)
    out["optimal"] = {"row": {**common, "method": OPTIMAL, "family": "optimal", "status": "ok", "reason": "",
                              **scalar_results(opt), "auc": opt.get("opt_auc")},
                      "curves": {"curve": np.asarray(opt["opt_curve"], np.float64).tolist()}}
    out["pixels"] = {"err": sel0.err, "gt": gt_vals.astype(np.float32)}
    conf_maps = {}
    mp_ = h * w / 1e6
    for mp in todo:
        m = mp.method
        row = {**common, "method": mp.label, "family": m.family,
               "optional_used": ",".join(sorted(set(m.optional_needs) & inputs.available()))}
        entry = {"key": task.method_keys[mp.label], "row": row}
        out["methods"][mp.label] = entry
        missing = sorted(set(m.needs) - inputs.available())
        if missing:
            why = problems.get(missing[0], "not provided by this input/dataset")
            row.update(status="unavailable", reason=f"needs '{missing[0]}': {why}")
            continue
        wkey = (mp.label, repr(sorted(m.params.items())))
        try:
            conf, t = time_call(lambda: m(inputs), warmup=0 if wkey in _WARM else max(task.warmup, 0),
                                repeats=max(task.repeats, 1))
        except MissingInputError as exc:
            row.update(status="unavailable", reason=str(exc))
            continue
        except Exception as exc:  # a method (or a plugin) that raises: counted, reported, never a traceback
            row.update(status="failed", reason=f"{type(exc).__name__}: {str(exc)[:400]}")
            continue
        _WARM.add(wkey)
        oriented = conf if m.higher_is_better else -conf
        sel = select_pixels(gt, masks, disp, oriented, protocol)
        res = frame_result(sel.err, sel.conf, protocol, gt=gt_vals)
        row.update(status="ok", reason="", **scalar_results(res), time_ms=t["median_s"] * 1e3,
                   cpu_ms=t["cpu_median_s"] * 1e3, ms_per_mp=t["median_s"] * 1e3 / mp_)
        entry["curves"] = curve_results(res)
        entry["conf"] = sel.conf
        if task.save_maps:
            conf_maps[mp.label] = conf.astype(np.float16) if np.all(np.isfinite(conf)) else conf
    if task.save_maps:
        out["maps"] = {"disparity": disp, "gt": gt, "valid": sel0.valid,
                       **({"reldepth": inputs.reldepth} if inputs.reldepth is not None else {}),
                       **{"conf/" + k: v for k, v in conf_maps.items()}}
    return out


def _short(path) -> str:
    """A file read, named without the machine's folders: its last three path components."""
    if not path:
        return ""
    return "/".join(Path(path).parts[-3:])


def _load_extras(task: Task, inputs: Inputs, needs: set, gt, out) -> Dict[str, str]:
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
            out["meta"]["reldepth"] = prior.describe()
            rho = prior_disparity_spearman(rel, inputs.disparity)
            out["meta"]["prior_spearman"] = rho
        except ConfbenchError as exc:
            problems["reldepth"] = str(exc)
    elif "reldepth" in needs and task.reldepth in (None, "none"):
        problems["reldepth"] = "no relative-depth prior configured (--reldepth none)"
    return problems
