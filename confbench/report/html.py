"""``confbench report RUN``: one static HTML page for people (no server, no network).

Everything is inline: figures as base64 PNG ``data:`` URIs, the small sorting script and the
style sheet in the page. Sections: provenance (versions, machine, protocol, prior, datasets,
inputs, methods with their resolved parameters, overrides, failures, warnings), Tables II/III
(and the extra-criterion tables) with their intervals, the ROC figure, per-frame confidence
maps beside the input disparity and its error map (frames saved under ``maps/``), and the
per-frame results table, sortable by clicking a column header. After loading, the page sets
``data-images-ok`` on ``<body>`` to the number of images that decoded (used by the test).
"""
from __future__ import annotations

import base64
import html
import json
import re
from pathlib import Path
from typing import List, Optional, Sequence

from ..atomic import atomic_write_text
from .tables import display_name, footer, reldepth_label, render_tables

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:24px auto;max-width:1400px;
color:#1b1b1b;padding:0 16px}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;padding-bottom:4px;margin-top:2em}
table{border-collapse:collapse;margin:8px 0;font-size:13px}
th,td{border:1px solid #d0d0d0;padding:3px 7px;text-align:right}
th{background:#f2f2f2;cursor:default}td:first-child,td:nth-child(2),th:first-child{text-align:left}
table.sortable th{cursor:pointer}table.sortable th:after{content:" \\2195";color:#999}
.note{font-size:12px;color:#444;margin:2px 0}.warn{color:#a40000;font-weight:600}
img{max-width:100%;border:1px solid #eee}dl{display:grid;grid-template-columns:max-content auto;gap:2px 12px}
dt{font-weight:600}dd{margin:0}code{font-size:12px}
"""

_JS = """
function sortTable(th){const t=th.closest('table'),i=[...th.parentNode.children].indexOf(th);
const b=t.tBodies[0],rows=[...b.rows],asc=th.dataset.asc!=='1';th.dataset.asc=asc?'1':'0';
const v=r=>{const s=r.cells[i].textContent.trim(),x=parseFloat(s);return isNaN(x)?s:x};
rows.sort((a,c)=>{const x=v(a),y=v(c);if(typeof x===typeof y)return (x<y?-1:x>y?1:0)*(asc?1:-1);
return (typeof x==='number'?-1:1)*(asc?1:-1)});rows.forEach(r=>b.appendChild(r));}
window.addEventListener('load',()=>{document.querySelectorAll('table.sortable th').forEach(
th=>th.addEventListener('click',()=>sortTable(th)));const ok=[...document.images].filter(
i=>i.complete&&i.naturalWidth>0).length;document.body.dataset.imagesOk=String(ok);
document.body.dataset.images=String(document.images.length);});
"""


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _inline_md(text: str) -> str:
    t = _e(text)
    return re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t)


def md_to_html(md: str) -> str:
    """The Markdown produced by :mod:`confbench.report.tables` (headings, one pipe table,
    ``> `` note lines) as HTML."""
    out: List[str] = []
    lines = md.splitlines()
    i = 0
    while i < len(lines):
        l = lines[i]
        if l.startswith("### "):
            out.append(f"<h3>{_e(l[4:])}</h3>")
        elif l.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            head, body = rows[0], [r for r in rows[1:] if not all(set(c) <= {"-"} for c in r)]
            out.append("<table><thead><tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr></thead><tbody>"
                       + "".join("<tr>" + "".join(f"<td>{_inline_md(c)}</td>" for c in r) + "</tr>" for r in body)
                       + "</tbody></table>")
            continue
        elif l.startswith("> "):
            cls = "note warn" if ("SIMULATED" in l.upper() or "WARNING" in l or "Override" in l or "Failure" in l) else "note"
            out.append(f'<p class="{cls}">{_e(l[2:])}</p>')
        elif l.strip():
            out.append(f"<p>{_e(l)}</p>")
        i += 1
    return "\n".join(out)


def _img(png: bytes, alt: str) -> str:
    return f'<img alt="{_e(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">'


def _provenance(meta: dict) -> str:
    mach = meta.get("machine", {})
    items = [("confbench", f"{meta.get('confbench_version', '?')} (git {meta.get('git') or 'unknown'})"),
             ("run", f"started {meta.get('started', '?')}, finished {meta.get('finished', '?')}, status "
                     f"{meta.get('status', '?')}"),
             ("machine", f"{mach.get('cpu', '?')}; GPU {mach.get('gpu') or 'none'}; threads {mach.get('threads', {})}"),
             ("protocol", meta.get("protocol_text", "")),
             ("relative-depth prior", reldepth_label(meta))]
    for d in (meta.get("config") or {}).get("datasets", []):
        items.append(("dataset", f"{d.get('label') or d.get('name')} (adapter {d.get('name')}, split "
                                 f"{d.get('split') or '-'}, root {d.get('root') or '-'})"))
    for name, src in (meta.get("input_sources") or {}).items():
        items.append((f"input {name}", json.dumps(src, default=str)[:600]))
    for label, m in (meta.get("methods") or {}).items():
        prov = m.get("provenance") or ""
        items.append((f"method {display_name(meta, label)}",
                      f"{m.get('name', label)} ({m.get('family', '')}); params {json.dumps(m.get('params', {}), default=str)[:400]}"
                      + (f"; {prov}" if prov else "")))
    for o in meta.get("overrides") or []:
        items.append(("override", o))
    for f in meta.get("failures") or []:
        items.append(("failure", f))
    for w in meta.get("warnings") or []:
        items.append(("warning", w))
    return "<dl>" + "".join(f"<dt>{_e(k)}</dt><dd>{_e(v)}</dd>" for k, v in items) + "</dl>"


def _per_frame_table(meta: dict, pf) -> str:
    cols = [c for c in ("dataset", "input", "frame", "method", "status", "auc", "opt_auc", "ratio", "input_epe",
                        "coverage", "ms_per_mp") if c in pf.columns]
    cols += [c for c in pf.columns if c.startswith("auc_") and c not in cols]
    head = "".join(f"<th>{_e(c)}</th>" for c in cols)
    body = []
    for r in pf[cols].itertuples(index=False):
        cells = []
        for c, v in zip(cols, r):
            if c == "method":
                v = display_name(meta, v)
            elif isinstance(v, float):
                v = "" if v != v else f"{v:.4g}"
            cells.append(f"<td>{_e(v)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return (f'<table class="sortable" id="per-frame"><thead><tr>{head}</tr></thead><tbody>'
            + "".join(body) + "</tbody></table>")


def build_report(out, plot_methods: Optional[Sequence[str]] = None, max_map_frames: int = 12) -> str:
    """The page's HTML text for results folder ``out``."""
    from ..results import read_results, read_statistics
    from .plots import _mpl, confmap_figure, figure_bytes, roc_figure

    out = Path(out)
    meta, pf, sm, curves = read_results(out)
    tables = render_tables(meta, sm, pf, read_statistics(out))
    plt = _mpl()
    parts = [f"<h1>confbench report — {_e(out.name)}</h1>"]
    if meta.get("reldepth_simulated"):
        parts.append('<p class="note warn">The relative-depth prior was SIMULATED from ground truth: '
                     'prior-guided figures here do not measure a monocular network.</p>')
    parts.append("<h2>Provenance</h2>" + _provenance(meta))
    parts.append("<h2>Tables</h2>")
    parts += [md_to_html(t["md_table"]) for name, t in tables.items() if name != "tables"]
    parts.append("".join(f'<p class="note">{_e(l)}</p>' for l in footer(meta)))
    parts.append("<h2>ROC curves</h2>")
    fig, _ = roc_figure(meta, curves, sm, plot_methods)
    parts.append(_img(figure_bytes(fig, "png", 100), "ROC curves"))
    plt.close(fig)
    maps = sorted((out / "maps").rglob("*.npz")) if (out / "maps").is_dir() else []
    parts.append("<h2>Confidence maps and error maps</h2>")
    if not maps:
        parts.append('<p class="note">No frame maps were saved in this run (run.json save_maps = 0).</p>')
    for f in maps[:max_map_frames]:
        fig, rel = confmap_figure(f, out, meta, plot_methods)
        parts.append(f"<h3>{_e(rel)}</h3>" + _img(figure_bytes(fig, "png", 72), f"maps {rel}"))
        plt.close(fig)
    if len(maps) > max_map_frames:
        parts.append(f'<p class="note">{len(maps) - max_map_frames} more saved frame(s) not shown.</p>')
    parts.append("<h2>Per-frame results (click a header to sort)</h2>" + _per_frame_table(meta, pf))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>confbench report — {_e(out.name)}</title><style>{_CSS}</style></head>\n<body>\n"
            + "\n".join(parts) + f"\n<script>{_JS}</script>\n</body></html>\n")


def write_report(out, dest=None, plot_methods: Optional[Sequence[str]] = None) -> Path:
    """Write ``<out>/report.html`` (or ``dest``) and return its path."""
    out = Path(out)
    p = Path(dest) if dest else out / "report.html"
    atomic_write_text(p, build_report(out, plot_methods))
    return p
