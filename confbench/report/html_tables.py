"""The report's tables (pure functions of summary.csv, per_frame.csv and statistics.json).

* :func:`headline_table2`: Table II in the paper's shape: one row per (dataset, input network),
  the paper's methods (CCNN, LGC, OTB, SEDNet, DDCV; each filled only by the method that is that
  entry, else '-': :mod:`.columns`, whose notes the page prints below it), the best of the other
  methods and the optimum, each AUC with its bootstrap interval; best per row bold, † when the
  stored test does not show it beats the runner-up, ‡ on inputs possibly trained on the data;
* :func:`wide_tables`: every method as a ROW, one column per (dataset, input) (a few per table,
  so no table is wider than the page), per AUC criterion;
* :func:`table3`: time per megapixel, methods as rows.
"""
from __future__ import annotations

from typing import Dict, List, Optional, Tuple

from .columns import paper_columns
from .html_base import DECIMALS, auc_decimals, chunks, e, finite, interval, num, row_keys, table
from .ranking import groups, ranked
from .tables import DAGGER, DDAGGER, display_name, family, method_order, table3_frame, trained_on

#: (dataset, input) columns per wide table (keeps every table within a 1400 px page)
WIDE_COLUMNS = 8


def _iv(stats, col: str, key) -> dict:
    return ((stats.intervals.get(col) or {}).get(key) or {}) if stats is not None else {}


def auc_cell(meta, stats, ds, inp, m, value, dec, best: Optional[str], col: str = "auc") -> Tuple[str, dict]:
    """One AUC with its interval below it; bold (+ † when not shown significant) for the row's best."""
    if not finite(value):
        return "-", {"data-m": m}
    sig = (stats.significance.get((ds, inp)) or {}) if stats is not None and col == "auc" else {}
    mark = f"<sup>{DAGGER}</sup>" if m == best and sig.get("best") == m and not sig.get("significant") else ""
    iv = _iv(stats, col, (ds, inp, m))
    ci = interval(iv.get("lo"), iv.get("hi"), dec, col)
    return num(value, dec, col) + mark + (f"<br>{ci}" if ci else ""), {"data-m": m, "class": "best" if m == best
                                                                        else None}


def _input_cell(meta, ds, inp) -> str:
    return e(inp) + (f" <sup>{DDAGGER}</sup>" if trained_on(meta, ds, inp) else "")


def headline_table2(meta: dict, sm, stats) -> str:
    """Table II in the paper's shape (see the module docstring)."""
    dec = auc_decimals(meta)
    gs = groups(sm)
    present = [m for m in dict.fromkeys(sm[sm.n_frames > 0].method) if m != "optimal"]
    cols = [(c.title, c.label) for c in paper_columns(meta, present, keep_empty=True)]
    shown = {label for _, label in cols if label}
    heads = ["dataset", "input network", "frames", "input EPE (px)"]
    heads += [f"{e(t)}<br><small>{e(display_name(meta, label))}</small>" if label and display_name(meta, label) != t
              else e(t) for t, label in cols]
    heads += ["best of the others", "optimal"]
    rows = []
    for ds, inp, g in gs:
        by = {str(r.method): r for r in g.itertuples()}
        order = ranked(meta, g)
        best = order[0] if order and finite(by[order[0]].auc) else None
        other = next((m for m in order if m not in shown and finite(by[m].auc)), None)
        cells = [(e(ds), None), (_input_cell(meta, ds, inp), None),
                 (num(by["optimal"].n_frames if "optimal" in by else None, 0, "n_frames"), {"data-m": "optimal"}),
                 (num(g.input_epe.iloc[0], DECIMALS["epe"], "input_epe"), {"data-m": str(g.method.iloc[0])})]
        for _, label in cols:
            cells.append(auc_cell(meta, stats, ds, inp, label, by[label].auc if label in by else None, dec, best)
                         if label else ("-", None))
        if other:
            html_, a = auc_cell(meta, stats, ds, inp, other, by[other].auc, dec, best)
            cells.append((html_ + f'<br><span class="mname">{e(display_name(meta, other))}</span>', a))
        else:
            cells.append(("-", None))
        cells.append(auc_cell(meta, stats, ds, inp, "optimal", by["optimal"].auc if "optimal" in by else None, dec,
                              None))
        rows.append((row_keys(ds, inp), cells))
    return table(heads, rows, cls="sortable headline", tid="table2-headline")


def _wide_head(ds: str, inp: str) -> str:
    return f'<span class="ds">{e(ds)}</span><br>{e(inp)}'


def wide_tables(meta: dict, sm, stats, col: str = "auc", tid: str = "wide") -> str:
    """Every method as a row, (dataset, input) as columns, at most :data:`WIDE_COLUMNS` per table."""
    dec = auc_decimals(meta)
    gs = groups(sm)
    labels = method_order(meta, [m for m in dict.fromkeys(sm.method) if m != "optimal"])
    fams = dict(zip(sm.method.astype(str), sm.family.astype(str))) if "family" in sm else {}
    parts = []
    for i, chunk in enumerate(chunks(gs, WIDE_COLUMNS)):
        by = {(ds, inp): {str(r.method): r for r in g.itertuples()} for ds, inp, g in chunk}
        bests = {(ds, inp): (ranked(meta, g, col) or [None])[0] for ds, inp, g in chunk}
        heads = ["method", "family"] + [_wide_head(ds, inp) for ds, inp, _ in chunk]
        rows = []
        for m in labels + ["optimal"]:
            cells = [(e(display_name(meta, m)), {"class": "name"}), (e(family(meta, m) or fams.get(m, "")), None)]
            for ds, inp, _ in chunk:
                r = by[(ds, inp)].get(m)
                v = getattr(r, col, None) if r is not None else None
                if m == "optimal" and col != "auc" and r is not None:
                    v = getattr(r, "opt_" + col, v)
                    c = ("-" if not finite(v) else num(v, dec, "opt_" + col), {"data-ds": ds, "data-inp": inp})
                else:
                    c = auc_cell(meta, None, ds, inp, m, v, dec, bests[(ds, inp)], col)
                    c = (c[0], {**(c[1] or {}), "data-ds": ds, "data-inp": inp})
                cells.append(c)
            rows.append(({"data-m": m}, cells))
        parts.append(table(heads, rows, tid=f"{tid}-{i}"))
    return "\n".join(parts)


def table3(meta: dict, pf) -> str:
    """Table III with methods as rows: median ms/MP over all frames and per dataset."""
    df = table3_frame(meta, None, pf)
    if df.empty:
        return '<p class="note">No timed method results.</p>'
    ds_cols = [c for c in df.columns if c.startswith("ms/MP ")]
    heads = ["method", "family", "ms / MP (median)", "frames timed"] + \
            [f'<span class="ds">{e(c[6:])}</span><br>ms / MP' for c in ds_cols]
    rows = []
    d = DECIMALS["ms"]
    for rd in df.to_dict("records"):
        why = rd["untimed"]
        cells = [(e(rd["display"]), {"class": "name"}), (e(rd["family"]), None),
                 (e(why) if why else num(rd["ms_per_mp"], d, "ms_per_mp", src="pf-median"), None),
                 (str(int(rd["frames_timed"])), None)]
        for c in ds_cols:
            cells.append((e(why) if why else num(rd[c], d, "ms_per_mp", src="pf-median", ds=c[6:]), None))
        rows.append(({"data-m": rd["method"]}, cells))
    return table(heads, rows, tid="table3")


def significance_notes(meta: dict, stats) -> List[str]:
    """The † footnotes: which best entries the stored tests do not show to beat the runner-up."""
    if stats is None:
        return ["No statistics.json: no intervals and no significance marks (confbench summarize RUN computes them)."]
    notes: Dict[str, List[str]] = {"untested": [], "tested": []}
    for (ds, inp), t in stats.significance.items():
        if t.get("significant"):
            continue
        if t.get("untested"):
            notes["untested"].append(f"{ds} / {inp}")
        else:
            notes["tested"].append(f"{ds} / {inp} ({display_name(meta, t['best'])} vs {display_name(meta, t['second'])}:"
                                   f" p = {t['p_boot']:.2g} bootstrap, {t['p_wilcoxon']:.2g} Wilcoxon, "
                                   f"{t['n_frames']} frames)")
    out = []
    if notes["tested"]:
        out.append(f"{DAGGER} best not significantly better than the runner-up (paired bootstrap over the same "
                   f"frames, {stats.level:.0%} level): " + "; ".join(notes["tested"]) + ".")
    if notes["untested"]:
        out.append(f"{DAGGER} no test possible (fewer than 2 common frames): " + "; ".join(notes["untested"]) + ".")
    return out
