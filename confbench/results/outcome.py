"""What a run reports at its end, folded from the task records (computed now or reused)."""
from __future__ import annotations

import re
from collections import Counter
from typing import Dict, List, Optional, Tuple

import numpy as np

from .records import FrameResult, MethodResult, RunOutcome


def _need(reason: str) -> str:
    """What an 'unavailable' reason says is missing, in a few words ("'cost_volume'", "weights")."""
    m = re.search(r"needs '([^']+)'", reason)
    if not m:
        return reason[:60]
    what = m.group(1)
    return "an input network's own maps" if what.startswith("aux:") else repr(what)


class OutcomeBuilder:
    """Add every task's records with :meth:`add`; :meth:`finish` gives the :class:`RunOutcome`."""

    def __init__(self, explicit_methods: bool = True):
        self.explicit = explicit_methods
        self.unavailable: Dict[str, list] = {}
        self.ran: Counter = Counter()
        self.failures: List[str] = []
        self.lost: List[str] = []
        self.scale: List[str] = []
        self.neg: Dict[Tuple[str, str], list] = {}
        self.seen: Counter = Counter()
        self.negative: Dict[Tuple[str, str], list] = {}
        self.frames: Counter = Counter()

    def add(self, dataset: str, input_name: str, frame_id: str, frame: Optional[FrameResult],
            methods: Dict[str, Optional[MethodResult]]) -> None:
        where = f"{dataset}/{input_name}/{frame_id}"
        if frame is None:
            return
        meta = frame.meta or {}
        if meta.get("scale_warning"):
            self.scale.append(f"input '{input_name}' on {dataset}/{frame_id}: {meta['scale_warning']} "
                              f"(accepted: sanity check off)")
        self.frames[(dataset, input_name)] += 1
        if meta.get("negative_share"):
            self.negative.setdefault((dataset, input_name), []).append((frame_id, float(meta["negative_share"])))
        rho = meta.get("prior_spearman")
        if rho is not None:
            self.seen[(dataset, input_name)] += 1
            if rho < 0:
                self.neg.setdefault((dataset, input_name), []).append((frame_id, rho))
        for label, rec in methods.items():
            if rec is not None and rec.status == "ok":
                self.ran[label] += 1
            if rec is not None and rec.status == "unavailable":
                self.unavailable.setdefault(label, []).append((where, rec.row.get("reason", "")))
            if rec is not None and rec.status == "failed":
                self.failures.append(f"{label} on {where}: {rec.row.get('reason', '')}")
        if frame.status == "failed":
            self.failures.append(f"input '{input_name}' on {dataset}/{frame_id}: {frame.row.get('reason', '')}")
        elif frame.status == "skipped":
            self.lost.append(f"{where}: {frame.row.get('reason', '')}")

    def finish(self, overrides: List[str], keep_going: bool, skip_missing: bool) -> RunOutcome:
        warnings = []
        for (ds, inp), items in sorted(self.neg.items()):
            med = float(np.median([r for _, r in items]))
            warnings.append(f"the relative-depth prior is anti-correlated with input '{inp}' on {len(items)} of "
                            f"{self.seen[(ds, inp)]} frame(s) of {ds} (median Spearman {med:.2f}, e.g. frame "
                            f"{items[0][0]}): it must be larger = closer; if the files hold depth, pass "
                            f"--reldepth-orientation farther (or orientation = \"farther\" in the config)")
        for (ds, inp), items in sorted(self.negative.items()):
            worst = max(items, key=lambda x: x[1])
            warnings.append(f"input '{inp}' on {ds}: negative disparities on {len(items)} of {self.frames[(ds, inp)]} "
                            f"frame(s) (up to {100 * worst[1]:.2g} % of the valid pixels, frame {worst[0]}), counted "
                            f"as invalid pixels; a disparity map has none (sign flipped?)")
        not_run, not_applicable, groups = [], [], {}
        warnings_na = []
        for label, items in self.unavailable.items():
            if self.explicit and not self.ran[label]:
                not_run.append(f"{label} on {len(items)} task(s), e.g. {items[0][0]}: {items[0][1]}")
            elif self.explicit:   # ran elsewhere: where its inputs are missing is said, not a failure
                warnings_na.append(f"{label} ran on {self.ran[label]} task(s) but not on {len(items)} whose inputs "
                                   f"lack what it needs, e.g. {items[0][0]}: {items[0][1]}")
            else:
                groups.setdefault(_need(items[0][1]), []).append(label)
        for why, labels in groups.items():
            shown = ", ".join(labels[:4]) + (f" +{len(labels) - 4} more" if len(labels) > 4 else "")
            not_applicable.append(f"{shown} (need {why})")
        warnings += warnings_na
        return RunOutcome(not_run=not_run, not_applicable=not_applicable, failures=self.failures, lost=self.lost, warnings=warnings,
                          overrides=list(overrides) + self.scale, keep_going=keep_going, skip_missing=skip_missing)
