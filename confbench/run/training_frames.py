"""A model is never scored on the frames it was trained on, unless the user insists (and it is said).

A model trained by ``confbench train`` records its training frames in its sidecar
(``training_frames.frames``: the adapter's dataset name, the frame id, the dataset root and the
sha256 of the left image), which reaches the method's run.json record as ``model_provenance``. Planning compares each
evaluated frame with them: the same (dataset, frame id), or the same left image under another
name or folder, is a training frame. A ``folder`` dataset (a layout the user describes, whose
ids mean nothing outside it) is the same dataset only under the recorded root. Such a run is refused before any work (one line naming the
method, the frames and :data:`FLAG`); with the flag it goes on, a note says which frames of which
model were its training frames (run.json ``notes``, printed) and the method's record carries them
(``evaluated_on_training_frames``: part of its results' key, shown in the tables' weights note). With :data:`SKIP_FLAG` those
frames are left out of the whole run instead (every method, so comparisons stay paired; said),
which is the classic protocol: train on the first frames, evaluate on the rest.
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List

from ..errors import ConfigError

FLAG = "--allow-training-frames"
SKIP_FLAG = "--skip-training-frames"


def _trained(record: dict) -> List[dict]:
    side = record.get("model_provenance")
    if not isinstance(side, dict):
        return []
    return list((side.get("training_frames") or {}).get("frames") or [])


#: adapters whose frame ids are only meaningful under one root
ROOT_BOUND = {"folder"}


def _same_dataset(fr, adapter: str, root) -> bool:
    if adapter not in ROOT_BOUND:
        return True
    if not root or fr.left_path is None:
        return False
    return Path(fr.left_path).resolve().is_relative_to(Path(root).resolve())


def _left_sha(frame, memo: Dict[str, str]) -> str:
    from ..checksum import sha256_file

    if frame.left_path is None:
        return ""
    key = str(frame.left_path)
    if key not in memo:
        memo[key] = sha256_file(frame.left_path)
    return memo[key]


def overlaps(methods, frames: Dict[str, list]) -> Dict[str, List[str]]:
    """``{method label: ["dataset/frame", ...]}``: the evaluated frames each method was trained on."""
    out, memo = {}, {}
    for mp in methods:
        trained = _trained(mp.record)
        if not trained:
            continue
        ids = {}
        for t in trained:
            ids.setdefault((t.get("dataset"), t.get("frame")), []).append(t.get("root"))
        shas = {t.get("left_sha256") for t in trained if t.get("left_sha256")}
        hit = []
        for label, frs in frames.items():
            for fr in frs:
                adapter = fr.meta.get("adapter_dataset", fr.dataset)
                same_id = any(_same_dataset(fr, adapter, r) for r in ids.get((adapter, fr.frame_id), []))
                if same_id or (shas and _left_sha(fr, memo) in shas):
                    hit.append(f"{label}/{fr.frame_id}")
        if hit:
            out[mp.label] = hit
    return out


def check_training_frames(methods, frames: Dict[str, list], allow: bool, skip: bool = False):
    """``(frames, notes)``: refuse (ConfigError) a run that evaluates a model on its training frames;
    with ``skip`` those frames are removed from every dataset, with ``allow`` they are kept; the
    notes say which (empty when nothing overlaps)."""
    hits = overlaps(methods, frames)
    if not hits:
        return frames, []
    said = "; ".join(f"{m} on {', '.join(f[:4])}" + (f" ... ({len(f)} frames)" if len(f) > 4 else "")
                     for m, f in hits.items())
    if skip:
        drop = {f for fs in hits.values() for f in fs}
        kept = {k: [fr for fr in v if f"{k}/{fr.frame_id}" not in drop] for k, v in frames.items()}
        empty = sorted(k for k, v in kept.items() if not v)
        if empty:
            raise ConfigError(f"{SKIP_FLAG}: no frame of {', '.join(empty)} is left ({said}); evaluate other frames")
        return kept, [f"{SKIP_FLAG}: {len(drop)} training frame(s) left out of the run for every method: {said}"]
    if not allow:
        raise ConfigError(f"{said}: evaluation frame(s) the model was trained on; evaluate on other frames "
                          f"(--frames, or {SKIP_FLAG} to leave them out), or pass {FLAG} to score them anyway "
                          f"(said in run.json)")
    for mp in methods:
        if mp.label in hits:  # in the method's record too: its key, run.json and the tables' weights note
            mp.record["evaluated_on_training_frames"] = list(hits[mp.label])
    return frames, [f"{FLAG}: evaluated on its own training frames (scores are not a held-out comparison): {said}"]
