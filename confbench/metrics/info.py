"""Metadata of the reported quantities (torchmetrics-style): drives table bolding and labels."""
from __future__ import annotations

METRIC_INFO = {
    "auc": {"label": "AUC", "higher_is_better": False, "unit": "EPE px x density (x scale)"},
    "opt_auc": {"label": "optimal AUC", "higher_is_better": False, "unit": "as AUC"},
    "ratio": {"label": "AUC / optimal", "higher_is_better": False, "unit": "ratio, >= 1"},
    "input_epe": {"label": "input EPE", "higher_is_better": False, "unit": "px"},
    "input_d1": {"label": "input D1", "higher_is_better": False, "unit": "fraction (>3 px and >5 %)"},
    "input_bad3": {"label": "input bad-3", "higher_is_better": False, "unit": "fraction"},
    "coverage": {"label": "coverage", "higher_is_better": True, "unit": "fraction of valid GT pixels"},
    "ms_per_mp": {"label": "time / MP", "higher_is_better": False, "unit": "ms per megapixel"},
}
