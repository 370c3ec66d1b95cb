"""The ranking of every method per (dataset, input) and its per-frame drill-down.

One collapsible block per (dataset, input): its one-line verdict (best method, DDCV's rank) as
the summary; inside, every method from best to worst with its AUC, interval, ratio to the
optimum (summary.csv) and, per frame, its AUC (per_frame.csv; frames in chunks so the table stays
within the page; a frame without a result shows its status).
"""
from __future__ import annotations

from typing import List

from .html_base import DECIMALS, auc_decimals, chunks, details, e, finite, interval, num, row_keys, table
from .html_tables import _iv
from .ranking import groups, ranked
from .tables import display_name, family

#: frame columns per drill-down table
FRAME_COLUMNS = 8
#: frames shown per (dataset, input) (all of them are in per_frame.csv)
MAX_FRAMES = 48


def _verdict(meta, ds, inp, order, by, dec) -> str:
    if not order or not finite(by[order[0]].auc):
        return f"<b>{e(ds)} / {e(inp)}</b>: no method result"
    best = order[0]
    txt = (f"<b>{e(ds)} / {e(inp)}</b>: best {e(display_name(meta, best))} "
           f"({num(by[best].auc, dec, 'auc', ds=ds, inp=inp, m=best)})")
    ddcv = next((m for m in order if (meta.get("methods", {}).get(m) or {}).get("name") == "ddcv"), None)
    if ddcv and ddcv != best:
        txt += (f"; {e(display_name(meta, ddcv))} rank {order.index(ddcv) + 1} of {len(order)} "
                f"({num(by[ddcv].auc, dec, 'auc', ds=ds, inp=inp, m=ddcv)})")
    return txt


def _frame_cell(pf_rows, m, fr, dec):
    r = pf_rows.get((m, fr))
    if r is None:
        return "", None
    if r.status != "ok" or not finite(r.auc):
        return f'<span class="st">{e(r.status)}</span>', None
    return num(r.auc, dec, "auc", src="per_frame"), {"data-frame": fr}


def _ranking_block(meta, stats, ds, inp, g, pf) -> str:
    dec = auc_decimals(meta)
    by = {str(r.method): r for r in g.itertuples()}
    order = ranked(meta, g)
    sub = pf[(pf.dataset.astype(str) == ds) & (pf.input.astype(str) == inp)]
    frames = list(dict.fromkeys(sub.frame.astype(str)))
    pf_rows = {(str(r.method), str(r.frame)): r for r in sub.itertuples()}
    shown = frames[:MAX_FRAMES]
    fchunks = chunks(shown, FRAME_COLUMNS)
    tables: List[str] = []
    for i, fr_chunk in enumerate(fchunks):
        heads = (["rank", "method", "family", "AUC", "95 % interval", "AUC / optimal"] if i == 0 else
                 ["rank", "method"]) + [f'<span class="fr">frame</span><br>{e(fr)}' for fr in fr_chunk]
        rows = []
        for k, m in enumerate(order + ["optimal"]):
            r = by.get(m)
            cells = [(str(k + 1) if m != "optimal" else "", None), (e(display_name(meta, m)), {"class": "name"})]
            if i == 0:
                iv = _iv(stats, "auc", (ds, inp, m))
                cells += [(e(family(meta, m) or (r.family if r is not None else "")), None),
                          (num(r.auc if r is not None else None, dec, "auc"), None),
                          (interval(iv.get("lo"), iv.get("hi"), dec) or "-", None),
                          (num(r.ratio if r is not None else None, DECIMALS["ratio"], "ratio"), None)]
            cells += [_frame_cell(pf_rows, m, fr, dec) for fr in fr_chunk]
            rows.append(({"data-m": m}, cells))
        tables.append(table(heads, rows, tid=None))
    more = (f'<p class="note">{len(frames) - len(shown)} more frame(s) in per_frame.csv.</p>'
            if len(frames) > len(shown) else "")
    body = f'<div class="rank" {_keys(ds, inp)}>' + "".join(tables) + more + "</div>"
    return details(_verdict(meta, ds, inp, order, by, dec), body, cls="group")


def _keys(ds, inp) -> str:
    return " ".join(f'{k}="{e(v)}"' for k, v in row_keys(ds, inp).items() if v is not None)


def ranking_blocks(meta: dict, sm, pf, stats) -> str:
    """One collapsible ranking + per-frame block per (dataset, input)."""
    return "\n".join(_ranking_block(meta, stats, ds, inp, g, pf) for ds, inp, g in groups(sm))
