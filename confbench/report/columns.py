"""Which method of a run fills each column of the paper-shaped Table II, and which weights it used.

The paper's columns are CCNN, LGC, OTB, SEDNet and DDCV (``PAPER_COLUMNS``). A column is filled
only by a method that IS that entry:

* CCNN: ``ccnn-official`` (the official weights, converted locally) when the run has it, else the
  CCNN trained here, whose footnote says how it was trained (iterations, share of the official
  schedule, frames) — never a different method under the paper's name;
* SEDNet: ``sednet`` (SEDNet's own uncertainty maps read from files, bound to their network) or
  ``-`` with a footnote: the head trained here (``sednet-head``) keeps its own name and column;
* LGC, OTB: confbench's ``lgc`` / ``otb``, trained here (their footnote says on what);
* DDCV: ``ddcv``.

Every column names its weights (model file and sha256) when the method has any (:func:`weights`),
from the method's full record in run.json.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import PurePath
from typing import List, Optional


def code_name(meta: dict, label: str) -> str:
    """The registry name of a method label of this run (a user's label may differ from it)."""
    return (meta.get("methods", {}).get(label) or {}).get("name", label)

#: the paper's Table II methods, by the code names that ARE them (first present wins)
PAPER_COLUMNS = (("CCNN", ("ccnn-official", "ccnn")), ("LGC", ("lgc",)), ("OTB", ("otb",)),
                 ("SEDNet", ("sednet",)), ("DDCV", ("ddcv",)))
#: why a column is '-' when the run has no method that is that entry
MISSING = {"SEDNet": "no SEDNet uncertainty maps in this run (bind a network's own sigma maps with the "
                     "`sednet` method, docs/methods.md); the head trained here, `sednet-head`, is not "
                     "SEDNet and is shown under its own name"}
MISSING_SHORT = {"SEDNet": "no SEDNet sigma maps; sednet-head is not SEDNet"}


@dataclass(frozen=True)
class PaperColumn:
    """One column of the paper-shaped table: its title, the run's method label (None: '-'), and
    the footnote that says what fills it (weights, training) or why it is empty, and its short
    form for the console."""
    title: str
    label: Optional[str]
    note: str
    short: str


def _record(meta: dict, label: str) -> dict:
    return (meta.get("methods") or {}).get(label) or {}


def weights(meta: dict, label: str) -> Optional[str]:
    """``"ccnn.onnx sha256 006e5a83…"``: the model file a method ran and its sha256 (first 8 hex
    digits shown; run.json has all 64), or None for a method without weights."""
    rec = _record(meta, label)
    sha = rec.get("model_sha256") or (rec.get("weights_provenance") or {}).get("sha256")
    if not sha:
        return None
    path = str(rec.get("model_path") or "")
    name = PurePath(path.split(" in the ")[0]).name if path else code_name(meta, label)
    return f"{name} sha256 {sha[:8]}"


def training(meta: dict, label: str) -> Optional[str]:
    """How confbench trained a learned method's weights (None: not trained here, e.g. official)."""
    rec = _record(meta, label)
    mp = rec.get("model_provenance")
    if isinstance(mp, dict) and mp.get("iterations") is not None and mp.get("training_frames"):
        return _trained_by_command(rec, mp)
    if isinstance(mp, dict) and mp.get("iterations") is not None:
        frames = len(mp.get("trained_on") or [])
        sched = mp.get("schedule") or {}
        share = (f", {100 * sched['fraction_reached']:.1f} % of the official schedule "
                 f"({sched['target_iterations']:,} iterations)" if sched.get("fraction_reached") else "")
        return (f"trained here: {mp['iterations']:,} iterations{share} on {frames} frames not of the "
                f"evaluated sets (paper: {mp.get('paper_training', '?')})")
    if rec.get("model_iterations") is not None:
        frames = len(rec.get("model_training_frames") or [])
        return f"trained here: {rec['model_iterations']:,} iterations on {frames} frames; no paper counterpart"
    return None


def _trained_by_command(rec: dict, mp: dict) -> str:
    """The training of a model from ``confbench train`` (its sidecar's ``training_frames``): frames,
    input, schedule reached, and whether this run scored it on some of those frames."""
    tf, sched = mp["training_frames"], mp.get("schedule") or {}
    share = (f", {100 * sched['fraction_reached']:.2f} % of the official schedule ({sched['target_iterations']:,} "
             f"iterations)" if sched.get("fraction_reached") is not None else "")
    text = (f"trained here (confbench train): {mp['iterations']:,} iterations{share} on {len(tf.get('frames') or [])} "
            f"frame(s) of {tf.get('dataset', '?')}, input {(tf.get('input') or {}).get('name', '?')} "
            f"(paper: {mp.get('paper_training', '?')})")
    seen = rec.get("evaluated_on_training_frames")
    if seen:
        text += f"; SCORED ON {len(seen)} OF ITS TRAINING FRAMES (--allow-training-frames): not held out"
    return text


def column_note(meta: dict, title: str, label: str) -> str:
    """The footnote of a filled column: the method, its weights and, if trained here, how."""
    parts = [f"{title} = `{code_name(meta, label)}`"]
    w = weights(meta, label)
    if w:
        parts.append(f"weights {w}")
    t = training(meta, label)
    if t:
        parts.append(t)
    elif code_name(meta, label) == "ccnn-official":
        parts.append("the official weights (595,140 iterations on KITTI 2012), converted locally")
    return "; ".join(parts)


def paper_columns(meta: dict, present: List[str], *, keep_empty: bool = False) -> List[PaperColumn]:
    """The paper's columns the run fills, in the paper's order (with ``keep_empty``, also the ones it
    cannot fill, as ``label=None`` with the reason)."""
    cols = []
    for title, codes in PAPER_COLUMNS:
        label = next((m for c in codes for m in present if code_name(meta, m) == c), None)
        if label is not None:
            here = " (trained here)" if training(meta, label) else ""
            cols.append(PaperColumn(title, label, column_note(meta, title, label),
                                    f"{title} = {code_name(meta, label)}{here}"))
        elif keep_empty:
            cols.append(PaperColumn(title, None, f"{title}: - = {MISSING.get(title, 'not in this run')}",
                                    f"{title}: - ({MISSING_SHORT.get(title, 'not in this run')})"))
    return cols
