"""Building blocks of the report page: escaping, the fixed number formats and sortable tables.

Every number the page prints from the results sits in its own element carrying ``data-col``
(the CSV column it comes from) and, on it or an ancestor, the keys of its row (``data-ds``,
``data-inp``, ``data-m``, ``data-frame``); ``data-src`` names the file when it is not
summary.csv (``per_frame``: per_frame.csv; ``ci``: statistics.json's interval, two numbers;
``pf-median``: the median over per_frame.csv's ok rows, Table III) and ``data-mul`` a factor
(100 for percentages). The page test re-reads those files and checks every such element.
"""
from __future__ import annotations

import html
import math
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

#: decimals printed per kind of number (stated on the page)
DECIMALS = {"epe": 2, "ratio": 2, "pct": 1, "ms": 1}


def e(x) -> str:
    return html.escape(str(x), quote=True)


def auc_decimals(meta: dict) -> int:
    """AUCs get 2 decimals when scaled (x100, the paper's unit), 4 when they are fractions."""
    return 2 if float(meta["protocol"].get("scale", 100.0)) >= 10 else 4


def finite(x) -> bool:
    try:
        return x is not None and math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def fixed(x, decimals: int) -> str:
    """``x`` with exactly ``decimals`` decimals; '-' when missing."""
    return f"{float(x):.{decimals}f}" if finite(x) else "-"


def attrs(d: Optional[Dict[str, object]]) -> str:
    return "".join(f' {k}="{e(v)}"' for k, v in (d or {}).items() if v is not None)


def num(x, decimals: int, col: str, **extra) -> str:
    """One printed number, tagged with the column it comes from (see the module docstring)."""
    if not finite(x):
        return "-"
    keys = {f"data-{k.replace('_', '-')}": v for k, v in extra.items()}
    return f'<span class="v"{attrs({"data-col": col, **keys})}>{fixed(x, decimals)}</span>'


def interval(lo, hi, decimals: int, col: str = "auc") -> str:
    """The bootstrap interval ``[lo, hi]`` of a value (statistics.json), or '' without one."""
    if not (finite(lo) and finite(hi)):
        return ""
    return (f'<span class="ci" data-col="{e(col)}" data-src="ci">[{fixed(lo, decimals)}, '
            f'{fixed(hi, decimals)}]</span>')


def row_keys(ds=None, inp=None, m=None, frame=None) -> Dict[str, object]:
    return {"data-ds": ds, "data-inp": inp, "data-m": m, "data-frame": frame}


Cell = Tuple[str, Optional[Dict[str, object]]]


def table(headers: Sequence[str], rows: Iterable[Tuple[Dict[str, object], Sequence[Cell]]],
          cls: str = "sortable", tid: Optional[str] = None, caption: str = "") -> str:
    """A table; ``headers`` are HTML, each row is (tr attributes, [(cell HTML, td attributes)]).
    Sortable tables sort on a header click (numbers numerically, '-' last)."""
    head = "".join(f"<th>{h}</th>" for h in headers)
    body: List[str] = []
    for tr, cells in rows:
        body.append(f"<tr{attrs(tr)}>" + "".join(f"<td{attrs(a)}>{c}</td>" for c, a in cells) + "</tr>")
    cap = f"<caption>{caption}</caption>" if caption else ""
    return (f'<table{attrs({"class": cls or None, "id": tid})}>{cap}<thead><tr>{head}</tr></thead>'
            f"<tbody>{''.join(body)}</tbody></table>")


def chunks(items: Sequence, size: int) -> List[Sequence]:
    """``items`` in consecutive pieces of at most ``size`` (tables that stay within the page width)."""
    return [items[i:i + size] for i in range(0, len(items), size)] or [items]


def details(summary_html: str, body: str, open_: bool = False, cls: str = "") -> str:
    return (f"<details{attrs({'class': cls or None})}{' open' if open_ else ''}><summary>{summary_html}</summary>"
            f"{body}</details>")
