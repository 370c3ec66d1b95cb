"""What a run reports at its end, folded from the task records (computed now or reused)."""
from __future__ import annotations

from collections import Counter
from typing import Dict, List, Optional, Tuple

import numpy as np

from .records import FrameResult, MethodResult, RunOutcome


class OutcomeBuilder:
    """Add every task's records with :meth:`add`; :meth:`finish` gives the :class:`RunOutcome`."""

    def __init__(self):
        self.failures: List[str] = []
        self.lost: List[str] = []
        self.scale: List[str] = []
        self.neg: Dict[Tuple[str, str], list] = {}
        self.seen: Counter = Counter()

    def add(self, dataset: str, input_name: str, frame_id: str, frame: Optional[FrameResult],
            methods: Dict[str, Optional[MethodResult]]) -> None:
        where = f"{dataset}/{input_name}/{frame_id}"
        if frame is None:
            return
        meta = frame.meta or {}
        if meta.get("scale_warning"):
            self.scale.append(f"input '{input_name}' on {dataset}/{frame_id}: {meta['scale_warning']} "
                              f"(accepted: sanity check off)")
        rho = meta.get("prior_spearman")
        if rho is not None:
            self.seen[(dataset, input_name)] += 1
            if rho < 0:
                self.neg.setdefault((dataset, input_name), []).append((frame_id, rho))
        for label, rec in methods.items():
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
        return RunOutcome(failures=self.failures, lost=self.lost, warnings=warnings,
                          overrides=list(overrides) + self.scale, keep_going=keep_going, skip_missing=skip_missing)
