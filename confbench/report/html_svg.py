"""The report's figures as inline SVG, drawn from the stored numbers (exact, small, no images):

* :func:`roc_panels`: one density-error panel per (dataset, input) from curves.npz; by default
  the best few methods of each panel, DDCV and the optimum are drawn, checkboxes show any other
  method (the page's script toggles ``display``; without script the default set stays drawn);
* :func:`dot_plot`: every method's AUC per (dataset, input), best first, with its bootstrap
  interval as whiskers (statistics.json) and the optimum as a dashed line.

Colours and line styles come from :mod:`confbench.report.style` (as in ``confbench plot``).
"""
from __future__ import annotations

import math
import re
from typing import Dict, List, Optional, Sequence

import numpy as np

from .html_base import auc_decimals, e, finite, fixed
from .html_tables import _iv
from .ranking import N_BEST as N_TOP, groups, ranked
from .style import FAMILY_COLOURS, LineStyle, method_styles
from .tables import code_name, display_name

HIDDEN = ' style="display:none"'
W, H = 430, 270
ML, MR, MT, MB = 48, 8, 20, 34


def _ticks(lo: float, hi: float, n: int = 5) -> List[float]:
    span = (hi - lo) or 1.0
    raw = span / n
    mag = 10 ** math.floor(math.log10(raw))
    step = next(s * mag for s in (1, 2, 2.5, 5, 10) if s * mag >= raw)
    t0 = math.ceil(lo / step) * step
    return [round(t0 + i * step, 10) for i in range(int((hi - t0) / step + 1e-9) + 1)]


def _tick_text(v: float) -> str:
    return f"{v:g}"


def _marker(st: LineStyle, x: float, y: float) -> str:
    if st.marker == "o":
        return f'<circle cx="{x:.1f}" cy="{y:.1f}" r="2.6"/>'
    if st.marker == "s":
        return f'<rect x="{x - 2.4:.1f}" y="{y - 2.4:.1f}" width="4.8" height="4.8"/>'
    if st.marker == "^":
        return f'<path d="M{x:.1f} {y - 3:.1f}l3 5.2h-6z"/>'
    return ""


def swatch(st: LineStyle, w: int = 30) -> str:
    """A short sample of a method's line (legend)."""
    mk = _marker(st, w / 2, 6) if st.marker else ""
    return (f'<svg class="sw" width="{w}" height="12" aria-hidden="true"><line x1="1" y1="6" x2="{w - 1}" y2="6" '
            f'stroke="{st.colour}" stroke-width="{st.width}" stroke-dasharray="{st.dash}"/>'
            f'<g fill="{st.colour}">{mk}</g></svg>')


def _curve(st: LineStyle, xs, ys, m: str, top: bool, on: bool, title: str) -> str:
    pts = " ".join(f"{x:.1f},{y:.1f}" for x, y in zip(xs, ys))
    mk = "".join(_marker(st, x, y) for x, y in list(zip(xs, ys))[::4]) if st.marker else ""
    return (f'<g class="curve" data-m="{e(m)}" data-top="{int(top)}"{"" if on else HIDDEN}>'
            f'<title>{e(title)}</title><polyline fill="none" stroke="{st.colour}" stroke-width="{st.width}" '
            f'stroke-dasharray="{st.dash}" points="{pts}"/><g fill="{st.colour}">{mk}</g></g>')


def _axes(xt, yt, fx, fy, xlabel: str, ylabel: str, title: str) -> str:
    out = [f'<text x="{W / 2:.0f}" y="13" class="tt">{e(title)}</text>',
           f'<rect x="{ML}" y="{MT}" width="{W - ML - MR}" height="{H - MT - MB}" class="frame"/>']
    for v in xt:
        x = fx(v)
        out.append(f'<line x1="{x:.1f}" y1="{MT}" x2="{x:.1f}" y2="{H - MB}" class="grid"/>'
                   f'<text x="{x:.1f}" y="{H - MB + 12}" class="xt">{_tick_text(v)}</text>')
    for v in yt:
        y = fy(v)
        out.append(f'<line x1="{ML}" y1="{y:.1f}" x2="{W - MR}" y2="{y:.1f}" class="grid"/>'
                   f'<text x="{ML - 4}" y="{y + 3:.1f}" class="yt">{_tick_text(v)}</text>')
    out.append(f'<text x="{(ML + W - MR) / 2:.0f}" y="{H - 4}" class="xl">{e(xlabel)}</text>'
               f'<text transform="translate(11 {(MT + H - MB) / 2:.0f}) rotate(-90)" class="xl">{e(ylabel)}</text>')
    return "".join(out)


def _ylabel(meta: dict) -> str:
    proto = meta["protocol"]
    metric = proto.get("metric", "epe")
    return {"epe": "EPE of retained pixels (px)", "d1": "D1 rate of retained pixels"}.get(
        metric, f"bad-{proto.get('tau', 3):g} rate of retained pixels")


def default_on(meta: dict, m: str, chosen: Optional[Sequence[str]] = None) -> bool:
    """Drawn whatever the ranking: the optimum, and DDCV (the method under study) or the
    ``chosen`` methods (``confbench report --plot-methods``)."""
    return m == "optimal" or (m in chosen if chosen else code_name(meta, m) == "ddcv")


def styles_of(meta: dict, sm) -> Dict[str, LineStyle]:
    fams = dict(zip(sm.method.astype(str), sm.family.astype(str))) if "family" in sm else {}
    return method_styles(meta, [str(m) for m in sm.method], fams)


def _roc_panel(meta, curves, dens, ds, inp, g, styles, dec, chosen) -> str:
    ms = {m: np.asarray(curves[f"{ds}|{inp}|{m}"], float) for m in list(g.method.astype(str))
          if f"{ds}|{inp}|{m}" in curves and np.all(np.isfinite(curves[f"{ds}|{inp}|{m}"]))}
    if not ms:
        return ""
    x0 = 1 if meta["protocol"].get("density_zero") == "omit" else 0
    d = dens[x0:]
    top = set(ranked(meta, g)[:N_TOP]) if not chosen else set()
    on = {m for m in ms if m in top or default_on(meta, m, chosen)} or set(ms)
    # the y axis fits the curves drawn by default; a curve switched on later is clipped at the top
    ymax = max(float(ms[m][x0:].max()) for m in on) or 1.0
    yt = _ticks(0.0, ymax * 1.04)
    ytop = max(yt[-1], ymax)
    fx = lambda v: ML + (W - ML - MR) * float(v)  # noqa: E731
    fy = lambda v: H - MB - (H - MB - MT) * float(v) / ytop  # noqa: E731
    aucs = dict(zip(g.method.astype(str), g.auc))
    order = [m for m in ranked(meta, g) if m in ms] + (["optimal"] if "optimal" in ms else [])
    clip = "clip-" + re.sub(r"[^A-Za-z0-9_-]", "_", f"{ds}-{inp}")
    body = [_axes([0, 0.25, 0.5, 0.75, 1], yt, fx, fy, "density", _ylabel(meta), f"{ds} — {inp}"),
            f'<clipPath id="{e(clip)}"><rect x="{ML}" y="{MT - 2}" width="{W - ML - MR}" '
            f'height="{H - MT - MB + 2}"/></clipPath><g clip-path="url(#{e(clip)})">']
    for m in reversed(order):       # best drawn last (on top)
        title = f"{display_name(meta, m)}: AUC {fixed(aucs.get(m), dec)}"
        body.append(_curve(styles[m], [fx(x) for x in d], [fy(y) for y in ms[m][x0:]], m, m in top, m in on, title))
    body.append("</g>")
    legend = [f'<li class="curve" data-m="{e(m)}" data-top="{int(m in top)}"'
              f'{"" if m in on else HIDDEN}>{swatch(styles[m], 24)} {e(display_name(meta, m))} '
              f'<span class="v" data-col="auc" data-m="{e(m)}">{fixed(aucs.get(m), dec)}</span></li>' for m in order]
    svg = (f'<svg viewBox="0 0 {W} {H}" class="roc" role="img" aria-label="ROC {e(ds)} {e(inp)}">'
           + "".join(body) + "</svg>")
    return (f'<figure class="panel" data-ds="{e(ds)}" data-inp="{e(inp)}">{svg}'
            f'<ul class="legend">{"".join(legend)}</ul></figure>')


def roc_controls(meta: dict, sm, styles, chosen=None) -> str:
    labels = [m for m in dict.fromkeys(sm[sm.n_frames > 0].method.astype(str)) if m != "optimal"]
    from .tables import method_order

    boxes = [f'<label><input type="checkbox" id="roc-top"{"" if chosen else " checked"}> best {N_TOP} of each '
             'panel</label>']
    for m in method_order(meta, labels) + ["optimal"]:
        chk = " checked" if default_on(meta, m, chosen) else ""
        boxes.append(f'<label class="mchk"><input type="checkbox" class="roc-m" value="{e(m)}"{chk}>'
                     f'{swatch(styles[m])}{e(display_name(meta, m))}</label>')
    return ('<div class="controls" id="roc-controls">' + "".join(boxes)
            + '<button type="button" data-roc="all">all</button><button type="button" data-roc="none">none</button>'
            + "</div>")


def roc_panels(meta: dict, curves: Dict[str, np.ndarray], sm, chosen: Optional[Sequence[str]] = None) -> str:
    """Checkboxes and one SVG panel per (dataset, input) with curves; ``chosen``: the methods
    drawn by default instead of each panel's best and DDCV."""
    dens = np.asarray(curves["__densities__"], float)
    styles = styles_of(meta, sm)
    dec = auc_decimals(meta)
    panels = [_roc_panel(meta, curves, dens, ds, inp, g, styles, dec, chosen) for ds, inp, g in groups(sm)]
    return roc_controls(meta, sm, styles, chosen) + '<div class="panels">' + "".join(p for p in panels if p) + "</div>"


def _dot_panel(meta, stats, ds, inp, g, styles, dec) -> str:
    by = dict(zip(g.method.astype(str), g.auc.astype(float)))
    order = [m for m in ranked(meta, g) if finite(by[m])]
    if not order:
        return ""
    ivs = {m: _iv(stats, "auc", (ds, inp, m)) for m in order}
    vals = [by[m] for m in order] + [v for m in order for v in (ivs[m].get("lo"), ivs[m].get("hi")) if finite(v)]
    if finite(by.get("optimal")):
        vals.append(by["optimal"])
    lo, hi = min(vals), max(vals)
    pad = (hi - lo) * 0.05 or 1.0
    lo, hi = lo - pad, hi + pad
    row, lw, top = 13, 160, 22
    h = top + row * len(order) + 30
    fx = lambda v: lw + (W - lw - MR) * (float(v) - lo) / (hi - lo)  # noqa: E731
    out = [f'<text x="{W / 2:.0f}" y="13" class="tt">{e(ds)} — {e(inp)}</text>']
    for v in _ticks(lo, hi, 4):
        x = fx(v)
        out.append(f'<line x1="{x:.1f}" y1="{top - 4}" x2="{x:.1f}" y2="{h - 26}" class="grid"/>'
                   f'<text x="{x:.1f}" y="{h - 14}" class="xt">{_tick_text(v)}</text>')
    if finite(by.get("optimal")):
        x = fx(by["optimal"])
        out.append(f'<line x1="{x:.1f}" y1="{top - 4}" x2="{x:.1f}" y2="{h - 26}" class="opt"/>'
                   f'<text x="{x + 3:.1f}" y="{h - 28}" class="ol">optimal</text>')
    for i, m in enumerate(order):
        y = top + row * i + row / 2
        col = FAMILY_COLOURS.get(styles[m].family, FAMILY_COLOURS["other"])
        iv = ivs[m]
        out.append(f'<g><title>{e(display_name(meta, m))}: {fixed(by[m], dec)}'
                   + (f" [{fixed(iv['lo'], dec)}, {fixed(iv['hi'], dec)}]" if finite(iv.get("lo")) else "")
                   + f'</title><text x="{lw - 6}" y="{y + 3.5:.1f}" class="yl{" hl" if default_on(meta, m) else ""}">'
                   f'{e(display_name(meta, m))}</text>')
        if finite(iv.get("lo")) and finite(iv.get("hi")):
            out.append(f'<line x1="{fx(iv["lo"]):.1f}" y1="{y:.1f}" x2="{fx(iv["hi"]):.1f}" y2="{y:.1f}" '
                       f'stroke="{col}" stroke-width="1.6"/>')
        out.append(f'<circle cx="{fx(by[m]):.1f}" cy="{y:.1f}" r="3.6" fill="{col}"/></g>')
    out.append(f'<text x="{(lw + W) / 2:.0f}" y="{h - 2}" class="xl">AUC (lower is better)</text>')
    return (f'<figure class="panel"><svg viewBox="0 0 {W} {h}" class="dots" role="img" '
            f'aria-label="AUC {e(ds)} {e(inp)}">' + "".join(out) + "</svg></figure>")


def dot_plot(meta: dict, sm, stats) -> str:
    styles = styles_of(meta, sm)
    dec = auc_decimals(meta)
    panels = [_dot_panel(meta, stats, ds, inp, g, styles, dec) for ds, inp, g in groups(sm)]
    fams = list(dict.fromkeys(st.family for m, st in styles.items() if m != "optimal"))
    key = " ".join(f'<span class="fam"><svg class="sw" width="10" height="10" aria-hidden="true"><circle cx="5" '
                   f'cy="5" r="4" fill="{FAMILY_COLOURS.get(f, FAMILY_COLOURS["other"])}"/></svg>{e(f or "other")}'
                   "</span>" for f in fams)
    return (f'<p class="note">Dot = AUC, whiskers = bootstrap interval (none with one frame), dashed line = '
            f"optimal; colour = family: {key}; DDCV in bold.</p>"
            '<div class="panels">' + "".join(p for p in panels if p) + "</div>")


def family_key(styles: Dict[str, LineStyle], labels: Sequence[str]) -> str:
    """One line sample per family present (the line-style legend)."""
    seen = {}
    for m in labels:
        st = styles.get(m)
        if st is not None and m != "optimal" and st.family not in seen:
            seen[st.family] = st
    return " ".join(f'<span class="fam">{swatch(LineStyle("#444", s.dash, s.mpl_dash, s.width, None, s.family))}'
                    f'{e(f or "other")}</span>' for f, s in seen.items())
