"""One look for every figure: the report's inline SVG and ``confbench plot``'s PNG/PDF share it.

* colours: the Okabe–Ito colour-blind-safe palette (black kept for the optimum), given to the
  methods in the run's method order, DDCV first (always vermillion); past six
  methods the colours come back with a marker (circle, square, triangle), and with the family's
  line style no two methods look alike; the dot plot colours by family (:data:`FAMILY_COLOURS`);
* one line style per family (``summary.csv``'s ``family`` column): prior-guided solid and
  thicker, learned dashed, cost-volume dash-dot, hand-crafted dotted, anything else long-dashed;
  the optimum is black, dashed;
* the colour maps of the map figures (all perceptually uniform and colour-blind-safe).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Optional, Sequence

from ..results.folder import method_order

#: Okabe & Ito (2008), without black (the optimum's) and yellow (too light on white)
PALETTE = ("#D55E00", "#0072B2", "#009E73", "#E69F00", "#CC79A7", "#56B4E9")
OPTIMAL_COLOUR = "#000000"
MARKERS = (None, "o", "s", "^")

#: family -> (SVG stroke-dasharray, matplotlib dash tuple (None = solid), line width in px)
FAMILY_LINES = {
    "prior-guided": ("", None, 2.4),
    "learned-onnx": ("7 3", (0, (7, 3)), 1.6),
    "precomputed": ("7 3", (0, (7, 3)), 1.6),
    "cost-volume": ("8 3 2 3", (0, (8, 3, 2, 3)), 1.6),
    "hand-crafted": ("2 2", (0, (2, 2)), 1.4),
}
OTHER_LINE = ("12 4", (0, (12, 4)), 1.6)
OPTIMAL_LINE = ("5 4", (0, (5, 4)), 1.8)

#: family -> colour (the dot plot: where each family lands)
FAMILY_COLOURS = {"prior-guided": "#D55E00", "learned-onnx": "#0072B2", "precomputed": "#56B4E9",
                  "cost-volume": "#009E73", "hand-crafted": "#7A7A7A", "other": "#CC79A7"}

#: colour maps of the map figures
CMAP_DISPARITY = "magma"
CMAP_ERROR = "inferno"
CMAP_CONFIDENCE = "viridis"
CMAP_PRIOR = "cividis"


@dataclass(frozen=True)
class LineStyle:
    colour: str
    dash: str                  # SVG stroke-dasharray ("" = solid)
    mpl_dash: Optional[tuple]  # matplotlib linestyle (None = solid)
    width: float
    marker: Optional[str]      # None, "o", "s" or "^"
    family: str

    @property
    def mpl_linestyle(self):
        return "-" if self.mpl_dash is None else self.mpl_dash


def family_of(meta: dict, label: str, fallback: str = "") -> str:
    return (meta.get("methods", {}).get(label) or {}).get("family", "") or fallback


def method_styles(meta: dict, labels: Sequence[str], families: Optional[Dict[str, str]] = None
                  ) -> Dict[str, LineStyle]:
    """A fixed style per method label (same in every panel and figure) plus ``"optimal"``;
    ``families`` (label -> family, e.g. from summary.csv) fills in labels run.json lacks."""
    families = families or {}
    order = method_order(meta, [m for m in dict.fromkeys(labels) if m != "optimal"])
    order.sort(key=lambda m: (meta.get("methods", {}).get(m) or {}).get("name", m) != "ddcv")   # DDCV first
    out: Dict[str, LineStyle] = {}
    for i, m in enumerate(order):
        fam = family_of(meta, m, families.get(m, ""))
        dash, mpl_dash, width = FAMILY_LINES.get(fam, OTHER_LINE)
        marker = MARKERS[(i // len(PALETTE)) % len(MARKERS)]
        out[m] = LineStyle(PALETTE[i % len(PALETTE)], dash, mpl_dash, width, marker, fam)
    dash, mpl_dash, width = OPTIMAL_LINE
    out["optimal"] = LineStyle(OPTIMAL_COLOUR, dash, mpl_dash, width, None, "optimal")
    return out


def family_legend() -> Dict[str, str]:
    """Family -> the words for its line style (the page's legend)."""
    words = {"": "solid, thick", "7 3": "dashed", "8 3 2 3": "dash-dot", "2 2": "dotted", "12 4": "long dashes"}
    res = {fam: words[v[0]] for fam, v in FAMILY_LINES.items()}
    res["other"] = words[OTHER_LINE[0]]
    return res


def rank01(values, mask):
    """Each masked pixel's rank in [0, 1] (0 elsewhere): how confidence and prior maps are shown,
    so maps of methods with different scales compare."""
    import numpy as np
    from ..metrics.ranks import average_ranks

    out = np.zeros(values.shape, np.float32)
    v = values[mask]
    if len(v):
        out[mask] = (average_ranks(v) - 1) / max(len(v) - 1, 1)   # ties share their mean rank
    return out


def display_range(values, mask, percentile: float) -> float:
    """The upper end of a map's colour scale: its ``percentile`` over the masked pixels (1 if none)."""
    import numpy as np

    return float(np.percentile(values[mask], percentile)) if mask.any() else 1.0


#: percentiles that end the disparity and error colour scales
DISPARITY_PERCENTILE = 99
ERROR_PERCENTILE = 95
