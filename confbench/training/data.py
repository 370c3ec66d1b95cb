"""The frames ``confbench train`` learns from: any dataset adapter, any one input source, as a run.

The dataset, its frames and the input are resolved by the run's own machinery
(:func:`confbench.run.plan.discover`, :func:`confbench.run.sanity.preflight_inputs` for ``--pred``
folders: missing files, ambiguity, scale and padding against the GT; :func:`confbench.run.sources.get_source`),
so a training set is described exactly as an evaluation: ``--dataset D --root R --frames SPEC``
and ``--input NAME`` (a built-in matcher: sgbm, bm, ...) or ``--pred NAME=DIR[:opts]``.

``--frames SPEC``: comma-separated frame ids, or ``first:N`` (the first N frames in the adapter's
order; the classic protocol trains on the first 20 frames of KITTI 2012). Conventions of a
:class:`TrainingFrame`: disparities float32 (H, W) pixels, NaN = invalid; images uint8 RGB.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional, Tuple

import numpy as np

from ..checksum import sha256_file
from ..config import DatasetSpec, RunConfig, parse_pred, split_csv
from ..errors import ConfigError, InputError


@dataclass
class TrainingFrame:
    """One training frame: ``name`` = ``dataset/frame_id``; maps as in the module docstring."""

    name: str
    disp: np.ndarray
    gt: np.ndarray
    left: np.ndarray
    right: Optional[np.ndarray]
    #: (4, H, W) multi-scale stack (full, 1/2, 1/4, 1/8 resolution, upsampled; sednet-head only)
    stack: Optional[np.ndarray] = None


def input_spec(input_name: Optional[str], pred: Optional[List[str]]) -> dict:
    """The one input a model is trained on: ``--input NAME`` or one ``--pred NAME=DIR[:opts]``."""
    pred = list(pred or [])
    if bool(input_name) == bool(pred) or len(pred) > 1:
        raise ConfigError("confbench train needs exactly one input: --input NAME (a built-in matcher, e.g. sgbm) "
                          "or one --pred NAME=DIR (a model is trained per input algorithm)")
    return {"name": input_name} if input_name else parse_pred(pred[0])


def _frame_ids(spec: Optional[str]) -> Tuple[Optional[List[str]], Optional[int]]:
    if not spec:
        raise ConfigError("confbench train needs --frames: comma-separated frame ids or first:N "
                          "(the frames trained on are refused as evaluation frames later)")
    if spec.startswith("first:"):
        try:
            n = int(spec.split(":", 1)[1])
        except ValueError:
            n = 0
        if n < 1:
            raise ConfigError(f"--frames {spec}: first:N needs a positive integer N")
        return None, n
    return split_csv(spec), None


def training_config(dataset: str, root: Optional[str], frames: Optional[str], spec: dict) -> RunConfig:
    """The run configuration that describes the training set (no methods)."""
    ids, limit = _frame_ids(frames)
    return RunConfig(datasets=[DatasetSpec(name=dataset, root=root, frames=ids, limit=limit)], inputs=[spec],
                     methods=[], methods_auto=False)


def load_training_frames(cfg: RunConfig, cache_dir: Optional[str] = None, stack: bool = False):
    """``(frames, record)``: the :class:`TrainingFrame` list and what the sidecar records of it
    (adapter, root, input, frame ids, each frame's left-image sha256); ``stack``: the input's
    multi-scale stack too."""
    from ..run.plan import _inputs_of, discover
    from ..run.sanity import preflight_inputs
    from ..run.sources import get_source

    found, _, notes = discover(cfg)
    d = cfg.datasets[0]
    checks = preflight_inputs(cfg, found, _inputs_of)
    if checks.missing:
        raise InputError(f"{len(checks.missing)} training input file(s) missing: {checks.missing[0]}")
    spec = {**cfg.inputs[0], **checks.resolved.get((d.key, cfg.inputs[0]["name"]), {})}
    source = get_source(spec)
    out, listed = [], []
    root = str(Path(d.root).resolve()) if d.root else None
    for fr in found[d.key]:
        if fr.gt is None:
            raise ConfigError(f"{d.key}/{fr.frame_id}: no ground truth; training needs GT on every frame")
        maps = source.provide(fr, Path(cache_dir) if cache_dir else None, needs=frozenset({"disparity", "stack"} if stack else {"disparity"}))
        gt = fr.load_gt()
        if maps.disparity.shape != gt.shape:
            raise InputError(f"input '{spec['name']}' for {d.key}/{fr.frame_id}: shape {maps.disparity.shape} "
                             f"differs from the GT {gt.shape}")
        adapter = fr.meta.get("adapter_dataset", fr.dataset)
        out.append(TrainingFrame(f"{adapter}/{fr.frame_id}", maps.disparity, gt, fr.load_left(),
                                 fr.load_right() if fr.right_path else None, maps.stack))
        listed.append({"dataset": adapter, "frame": fr.frame_id, "root": root,
                       "left_sha256": sha256_file(fr.left_path) if fr.left_path else None})
    record = {"dataset": d.name, "root": root,
              "input": source.describe(), "frames": listed, "notes": notes + checks.notes}
    return out, record
