"""What ``confbench run`` prints: Table II in the paper's shape, compact enough for a 100-column
terminal, and a short Table III; the full tables are in ``RUN/tables/`` (pure functions of the
stored results, like every renderer).

Table II columns: the input's EPE, then the paper's methods (CCNN, LGC, OTB, SEDNet, DDCV), each
filled only by the method that is that entry (:mod:`.columns`: ``-`` when the run has none, e.g.
SEDNet without SEDNet's own maps), the best of the other methods (its name in a last column), and
the optimum; below it, one line per column saying which method and weights fill it. Lower is
better; ``*`` marks the best of a row, ``†`` a best not shown significantly better than the
runner-up (stored statistics).
"""
from __future__ import annotations

import math
from typing import Dict, List

from ..results.statistics import best_two
from .columns import MISSING_SHORT, paper_columns
from .tables import DAGGER, SIM_NOTE, code_name, display_name, fmt_num

WIDTH = 100


def _cell(v) -> str:
    return fmt_num(v) if v is not None and isinstance(v, float) and math.isfinite(v) else "-"


def _wrapped(text: str, indent: str = "  ") -> List[str]:
    import textwrap

    return textwrap.wrap(text, WIDTH, subsequent_indent=indent, break_on_hyphens=False)


def _short_name(meta: dict, label: str) -> str:
    name = display_name(meta, label)
    return name if len(name) <= 12 else code_name(meta, label)[:12]


def console_table2(meta: dict, summary, stats=None) -> str:
    """Table II, one line per (dataset, input), at most :data:`WIDTH` columns."""
    ok = summary[(summary.n_frames > 0)]
    present = [m for m in dict.fromkeys(ok.method) if m != "optimal"]
    pcols = paper_columns(meta, present, keep_empty=True)
    cols = [(c.title, c.label) for c in pcols]
    shown = {label for _, label in cols if label}
    sig = stats.significance if stats is not None else {}
    head = ["dataset / input", "EPE"] + [t for t, _ in cols] + ["best other", "", "optimal"]
    rows = []
    for (ds, inp), g in ok.groupby(["dataset", "input"], sort=False):
        by = dict(zip(g.method, g.auc.astype(float)))
        epe = float(g.input_epe.iloc[0])
        best, _ = best_two({m: by[m] for m in by if m != "optimal"})
        others = {m: v for m, v in by.items() if m not in shown and m != "optimal"}
        other, _ = best_two(others)
        t = sig.get((str(ds), str(inp)), {})
        mark = lambda m: ("*" + (DAGGER if t and t.get("best") == m and not t.get("significant") else "")  # noqa: E731
                          if m == best else "")
        cells = [f"{ds} / {inp}"[:24], fmt_num(epe)] + [_cell(by.get(label)) + mark(label) if label else "-"
                                                        for _, label in cols]
        cells += [(_cell(others[other]) + mark(other)) if other else "-",
                  _short_name(meta, other) if other else "", _cell(by.get("optimal"))]
        rows.append(cells)
    widths = [max(len(str(r[i])) for r in [head] + rows) for i in range(len(head))]
    line = lambda cells: "  ".join(str(c).ljust(w) if i == 0 or i == len(head) - 2 else str(c).rjust(w)  # noqa: E731
                                   for i, (c, w) in enumerate(zip(cells, widths))).rstrip()
    proto = meta["protocol"]
    what = {"epe": "EPE", "d1": "D1"}.get(proto.get("metric", "epe"), f"bad-{proto.get('tau', 3):g}")
    title = f"Table II: density-{what} AUC x{proto.get('scale', 100):g}, lower is better (* best, {DAGGER} not significant)"
    out = [title[:WIDTH], line(head)] + [line(r) for r in rows]
    said = [c.short for c in pcols if c.label or c.title in MISSING_SHORT]
    out += _wrapped("Columns: " + " · ".join(said) + " (weights: tables/table2.md)")
    if meta.get("reldepth_simulated"):
        out.append(f"DDCV's prior: {SIM_NOTE.upper()}")
    return "\n".join(out)


def console_table3(meta: dict, per_frame, limit: int = WIDTH) -> str:
    """Table III as wrapped ``name ms/MP`` pairs (median over frames; untimed methods left out)."""
    from .tables import table3_frame

    df = table3_frame(meta, None, per_frame)
    items = [f"{display_name(meta, r.method)} {fmt_num(r.ms_per_mp)}" for r in df.itertuples()
             if not r.untimed and isinstance(r.ms_per_mp, float) and math.isfinite(r.ms_per_mp)]
    first = "" if (meta.get("timing") or {}).get("warmup", 1) else " (warm-up 0: first calls included)"
    lines, cur = [], f"Table III: ms per megapixel (median){first}:"
    for it in items:
        if len(cur) + 3 + len(it) > limit:
            lines.append(cur)
            cur = "  " + it
        else:
            cur += ("  " if cur.endswith(":") else " · ") + it
    return "\n".join(lines + [cur])


def console_summary(meta: dict, summary, per_frame, stats=None) -> Dict[str, str]:
    """{"table2", "table3"}: the console's two blocks."""
    return {"table2": console_table2(meta, summary, stats), "table3": console_table3(meta, per_frame)}


def closing_line(out) -> str:
    """The run's last line: where its results are and how to see them."""
    return f"results: {out}  (tables: {out}/tables/tables.md; page: confbench report {out})"
