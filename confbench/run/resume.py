"""Resume: which planned (task, method) results are already stored under their current key, and
why the others must be computed, in words ("2 prediction file changed")."""
from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Optional

from ..results.folder import is_current, read_task, task_dir
from .plan import Plan

_REASONS = [
    (("frame", "input", "files"), "prediction file changed"),
    (("frame", "input", "source"), "input settings changed"),
    (("frame", "frame", "files", "gt"), "GT file changed"),
    (("frame", "frame", "files"), "frame files (images / masks) changed"),
    (("frame", "frame"), "GT decoding changed"),
    (("frame", "protocol"), "protocol changed"),
    (("frame", "confbench"), "confbench version changed"),
    (("frame", "format"), "results format changed"),
    (("frame", "sanity_check"), "sanity-check setting changed"),
    (("files",), "confidence file changed"),          # before "method": a record may name its files too
    (("reldepth",), "relative-depth prior changed"),
    (("method",), "method parameters or weights changed"),
]


def _get(d, path):
    for p in path:
        if not isinstance(d, dict):
            return None
        d = d.get(p)
    return d


def stale_reason(old_parts: Optional[dict], new_parts: dict) -> str:
    """Why a stored result no longer applies, in words ("prediction file changed")."""
    if not old_parts:
        return "stored without key parts"
    for path, why in _REASONS:
        a, b = _get(old_parts, path), _get(new_parts, path)
        if json.dumps(a, sort_keys=True, default=str) != json.dumps(b, sort_keys=True, default=str):
            return why
    return "inputs changed"


def _map_to_write(task, label: str, rec) -> bool:
    """A stored result whose confidence map ``--save-confidence`` asks for but is not on disk."""
    if not task.save_confidence or rec is None or rec.status != "ok":
        return False
    from .confmaps import missing

    return missing(task.save_confidence, task.dataset, task.input_name, label, task.frame.frame_id)


def mark_todo(plan: Plan, out: Path, force: bool) -> Counter:
    """Set each task's ``todo`` (labels whose stored result is not current) and count why."""
    reasons: Counter = Counter()
    for t in plan.tasks:
        if force:
            t.todo = [m.label for m in t.methods]
            continue
        frec, mrecs = read_task(out, t.relpath(), [m.label for m in t.methods])
        folder = task_dir(out, t.relpath())
        frame_ok = is_current(frec, t.frame_key, folder)
        frame_stale = frec is not None and frec.key != t.frame_key
        t.todo = []
        for m in t.methods:
            rec = mrecs[m.label]
            if frame_ok and is_current(rec, t.method_keys[m.label], folder):
                if not _map_to_write(t, m.label, rec):
                    continue
                t.todo.append(m.label)
                reasons["confidence map to write (--save-confidence)"] += 1
                continue
            t.todo.append(m.label)
            if rec is None and frec is None:
                reasons["new"] += 1
            elif rec is None:
                reasons["method added"] += 1
            elif rec.status in ("failed", "skipped"):
                reasons[f"previous attempt {rec.status}"] += 1
            elif not frame_ok and frame_stale:
                reasons[stale_reason({"frame": frec.parts}, {"frame": t.key_parts["frame"]})] += 1
            else:
                reasons[stale_reason(rec.parts, t.key_parts[m.label])] += 1
        if not t.todo and not frame_ok:
            t.todo = [m.label for m in t.methods]  # e.g. a task with no methods whose frame changed
            reasons[stale_reason({"frame": frec.parts}, {"frame": t.key_parts["frame"]}) if frec else "new"] += 1
        if not t.methods and not frame_ok:
            reasons["new" if frec is None else "frame changed"] += 1
    return reasons
