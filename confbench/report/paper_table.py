"""Table II in the paper's shape, for a paper to take: ``confbench table RUN --paper``.

Rows (dataset, input network); columns: the input's EPE, the paper's methods (CCNN, LGC, OTB,
SEDNet, DDCV, each filled only by the method that is that entry, :mod:`.columns`) or the methods
named, and the optimum. Conventions:

* one decimal rule per column: three significant digits of the column's median magnitude
  (:func:`column_decimals`), the same number of decimals on every row;
* best (lowest) AUC of a row in bold; ``†`` only where a test COULD show it: with fewer than
  :data:`MIN_TEST_FRAMES` common frames a two-sided Wilcoxon signed-rank test cannot reach
  p < 0.05 (its smallest p is 2 / 2^n), so no mark is set and the footnote says "too few frames
  for a test";
* the footnotes (which method and weights fill each column, the prior, the protocol, the marks)
  are text below the table: Markdown lines, or in LaTeX a ``\\footnotesize`` paragraph under a
  booktabs ``tabular`` (it needs ``\\usepackage{booktabs}`` and nothing else), with a caption
  that does not number the table (the paper numbers it).
"""
from __future__ import annotations

import math
import re
from typing import Dict, List, Optional, Sequence

import numpy as np

from ..errors import ConfigError
from .columns import PaperColumn, column_note, paper_columns
from .tables import (DAGGER, DDAGGER, SIM_NOTE, TRAINED_NOTE, _auc_title, _md, _tex_escape, display_name,
                     table2_frame, trained_on)

#: the fewest frames with which a two-sided Wilcoxon signed-rank test can reach p < 0.05 (2 / 2^6)
MIN_TEST_FRAMES = 6
FORMATS = ("md", "tex", "csv")


def column_decimals(values: Sequence[float]) -> int:
    """Decimals giving three significant digits to the column's median magnitude (0 to 4)."""
    v = np.abs(np.asarray([x for x in values if x is not None and math.isfinite(x)], float))
    v = v[v > 0]
    if not v.size:
        return 0
    return int(min(max(2 - math.floor(math.log10(float(np.median(v)))), 0), 4))


def _columns(meta: dict, present: List[str], methods: Optional[Sequence[str]]) -> List[PaperColumn]:
    if not methods:
        return paper_columns(meta, present, keep_empty=True)
    unknown = [m for m in methods if m not in present]
    if unknown:
        raise ConfigError(f"--methods: {', '.join(unknown)} not in this run's results (it has: "
                          f"{', '.join(present)}); name methods by their labels in summary.csv")
    return [PaperColumn(display_name(meta, m), m, column_note(meta, display_name(meta, m), m), m) for m in methods]


def _fmt(v, dec: int) -> str:
    return "-" if v is None or not math.isfinite(float(v)) else f"{float(v):.{dec}f}"


def _marks(stats, key, label_best: Optional[str], n_test: List[str]) -> str:
    """† when the stored test ran on enough frames and does not show the best beats the runner-up."""
    t = (stats.significance.get(key) if stats is not None else None) or {}
    if not t or t.get("best") != label_best or t.get("significant"):
        return ""
    if t.get("untested") or int(t.get("n_frames") or 0) < MIN_TEST_FRAMES:
        n_test.append(f"{key[0]} / {key[1]}")
        return ""
    return DAGGER


def paper_table(meta: dict, summary, stats=None, methods: Optional[Sequence[str]] = None) -> Dict[str, object]:
    """{"headers", "rows" (cells as text), "bold" (cell indices per row), "notes", "caption", "frame"}."""
    df = table2_frame(meta, summary)
    present = [c for c in df.columns if c not in ("dataset", "input", "input EPE", "D1", "coverage", "frames",
                                                   "optimal")]
    cols = _columns(meta, present, methods)
    labels = [c.label for c in cols]
    dec_epe = column_decimals(df["input EPE"])
    decs = [column_decimals(df[c.label]) if c.label else 0 for c in cols]
    dec_opt = column_decimals(df["optimal"])
    headers = ["dataset", "input network", "EPE"] + [c.title for c in cols] + ["optimal"]
    rows, bold, too_few, significant, trained = [], [], [], [], {}
    for _, r in df.iterrows():
        key = (str(r["dataset"]), str(r["input"]))
        note = trained_on(meta, *key)
        if note:
            trained[key[1]] = note
        vals = {m: float(r[m]) for m in labels if m and math.isfinite(float(r[m]))}
        best = min(vals, key=vals.get) if vals else None
        mark = _marks(stats, key, best, too_few)
        if mark:
            significant.append(key)
        cells = [key[0], key[1] + (f" {DDAGGER}" if note else ""), _fmt(r["input EPE"], dec_epe)]
        cells += [(_fmt(r[m], d) + (mark if m == best else "")) if m else "-" for m, d in zip(labels, decs)]
        rows.append(cells + [_fmt(r["optimal"], dec_opt)])
        bold.append({3 + labels.index(best)} if best else set())
    proto = meta["protocol"]
    caption = (f"{_auc_title(proto, None)[0].upper()}{_auc_title(proto, None)[1:]} of confidence methods per "
               f"input network (lower is better; best of each row in bold).")
    notes = [c.note for c in cols]
    if meta.get("reldepth_simulated"):
        notes.append(f"DDCV's relative-depth prior: {SIM_NOTE.upper()} (a synthetic prior, not a monocular network).")
    elif meta.get("reldepth") not in (None, "none"):
        rd = meta["reldepth"]
        notes.append("Relative-depth prior: " + (rd if isinstance(rd, str) else
                                                 ", ".join(f"{k}={v}" for k, v in rd.items())) + ".")
    if significant:
        notes.append(f"{DAGGER} best of its row not significantly better than the runner-up (paired bootstrap "
                     "over the same frames and Wilcoxon signed-rank, 5 % level).")
    if too_few:
        notes.append(f"No significance marks on {len(too_few)} row(s) ({'; '.join(too_few)}): too few frames for a "
                     f"test (fewer than {MIN_TEST_FRAMES}: a two-sided Wilcoxon signed-rank test cannot reach "
                     "p < 0.05).")
    notes += [f"{DDAGGER} {inp}: {TRAINED_NOTE} ({n})." for inp, n in trained.items()]
    text = meta.get("protocol_text", "")
    notes.append("EPE: the input network's mean end-point error (px). Optimal: the AUC of the ideal ranking by "
                 "the true error. " + (text if text.startswith("Protocol") else f"Protocol '{proto.get('name')}': {text}"))
    frame = df[["dataset", "input", "input EPE"] + [m for m in labels if m] + ["optimal"]]
    return {"headers": headers, "rows": rows, "bold": bold, "notes": notes, "caption": caption, "frame": frame}


def _tex_text(s: str) -> str:
    """A note or caption as LaTeX text: escaped, `code` in typewriter, "x100" as a times sign."""
    s = re.sub(r"`([^`]+)`", r"\\texttt{\1}", _tex_escape(s)).replace(" x100", r" $\times$100")
    return s.replace("<", "$<$").replace(">", "$>$")


def _tex(t: dict) -> str:
    cols = "ll" + "r" * (len(t["headers"]) - 2)
    out = ["% needs \\usepackage{booktabs}; nothing else", r"\begin{table}[t]", r"\centering",
           rf"\caption{{{_tex_text(t['caption'])}}}", rf"\begin{{tabular}}{{{cols}}}", r"\toprule",
           " & ".join(_tex_escape(h) for h in t["headers"]) + r" \\", r"\midrule"]
    for cells, b in zip(t["rows"], t["bold"]):
        out.append(" & ".join(rf"\textbf{{{_tex_escape(c)}}}" if i in b else _tex_escape(c)
                              for i, c in enumerate(cells)) + r" \\")
    out += [r"\bottomrule", r"\end{tabular}", r"\par\smallskip", r"\begin{minipage}{\linewidth}\footnotesize"]
    out += [_tex_text(n) + r"\par" for n in t["notes"]]
    out += [r"\end{minipage}", r"\end{table}"]
    return "\n".join(out) + "\n"


def render_paper_table(meta: dict, summary, stats=None, methods: Optional[Sequence[str]] = None,
                       fmt: str = "md") -> str:
    """The paper-shaped table as Markdown (notes as lines below), LaTeX or CSV (the numbers at full
    precision, code names as headers)."""
    if fmt not in FORMATS:
        raise ConfigError(f"--format {fmt}: use one of {', '.join(FORMATS)}")
    t = paper_table(meta, summary, stats, methods)
    if fmt == "csv":
        return t["frame"].to_csv(index=False, float_format="%.10g", lineterminator="\n")
    if fmt == "tex":
        return _tex(t)
    return (f"**{t['caption']}**\n\n" + _md(t["headers"], t["rows"], t["bold"]) + "\n\n"
            + "\n".join(f"> {n}" for n in t["notes"]) + "\n")
