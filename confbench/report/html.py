"""``confbench report RUN``: one static HTML page for people (no server, no network).

The page, top to bottom: the headline (Table II in the paper's shape with bootstrap intervals, an
AUC dot plot with interval whiskers, and per (dataset, input) the ranking of every method with
its per-frame AUCs, collapsible); the ROC panels (inline SVG from curves.npz: the best few
methods, DDCV and the optimum drawn, checkboxes for the others); side-by-side input, error, prior
and confidence maps of the best methods for the saved frames; every method as a row of a wide,
sortable table per criterion; Table III; the provenance, collapsed, last. Numbers are printed with
fixed decimals (stated on the page) and tagged with the CSV column they come from
(:mod:`confbench.report.html_base`); colours and line styles are those of ``confbench plot``
(:mod:`confbench.report.style`). Everything is inline (SVG, JPEG ``data:`` URIs, a small script).
After loading, the page sets on ``<body>``: ``data-images`` / ``data-images-ok`` (images and
decoded images), ``data-scroll-width`` / ``data-client-width`` and ``data-overflow`` (elements
reaching past the viewport's right edge); with the URL fragment ``#open-all`` it first opens
every collapsed block (used by the page test).
"""
from __future__ import annotations

from pathlib import Path

from ..atomic import atomic_write_text
from ..errors import ConfigError
from .html_base import DECIMALS, auc_decimals, e
from .html_frames import ranking_blocks
from .html_maps import maps_section
from .html_provenance import human, provenance
from .html_svg import dot_plot, family_key, roc_panels, styles_of
from .columns import paper_columns
from .html_tables import headline_table2, significance_notes, table3, wide_tables
from .page_assets import CSS, JS
from .ranking import groups
from .tables import DDAGGER, SIM_NOTE, TRAINED_NOTE, _auc_title, extra_criteria, trained_on


def _notes(lines) -> str:
    return "".join(f'<p class="note">{e(l)}</p>' for l in lines)


def _interval_lines(meta: dict, stats) -> list:
    if stats is None:
        return []
    pooled = meta["protocol"].get("pooling") == "pooled"
    return [f"[lo, hi] = {stats.level:.0%} bootstrap percentile interval over frames ({stats.n_boot} resamples, "
            f"seed {stats.seed}; {'pooled curve recomputed per resample' if pooled else 'mean of per-frame AUCs'});"
            " entries with one frame have none."]


def _headline(meta: dict, sm, stats) -> str:
    proto = meta["protocol"]
    trained = sorted({f"{inp}: {trained_on(meta, ds, inp)}" for ds, inp, _ in groups(sm) if trained_on(meta, ds, inp)})
    notes = [f"Numbers: AUCs with {auc_decimals(meta)} decimals, EPE and ratios with {DECIMALS['epe']}, "
             f"times with {DECIMALS['ms']} (ms per megapixel); protocol '{proto.get('name')}' (full text under "
             "Provenance). Bold: best of the row; each AUC's interval below it (statistics.json)."]
    notes += _interval_lines(meta, stats) + significance_notes(meta, stats)
    notes += [f"{DDAGGER} {TRAINED_NOTE}: {t}" for t in trained]
    present = [m for m in dict.fromkeys(sm[sm.n_frames > 0].method) if m != "optimal"]
    notes += ["Columns: " + " · ".join(c.note for c in paper_columns(meta, present, keep_empty=True)) + "."]
    return (f"<h2 id=\"table2\">Table II — {e(_auc_title(proto, None))} per input network (lower is better)</h2>"
            + headline_table2(meta, sm, stats) + _notes(notes))


def _wide(meta: dict, sm, stats) -> str:
    out = ["<h2 id=\"all-methods\">Every method, every (dataset, input) — click a header to sort</h2>",
           f"<h3>{e(_auc_title(meta['protocol'], None))}</h3>", wide_tables(meta, sm, stats, "auc", "wide-auc")]
    for c in extra_criteria(meta):
        col = f"auc_{c}"
        if col in sm:
            out += [f"<h3>{e(_auc_title(meta['protocol'], c))}</h3>", wide_tables(meta, sm, stats, col, f"wide-{c}")]
    return "\n".join(out)


def _subtitle(meta: dict, sm) -> str:
    gs = groups(sm)
    n_m = len([m for m in dict.fromkeys(sm.method) if m != "optimal"])
    frames = sum(len(v) for v in (meta.get("frames") or {}).values())
    return (f'<p class="sub">{len({g[0] for g in gs})} dataset(s), {len(gs)} (dataset, input) rows, {n_m} '
            f"confidence methods, {frames} frame(s); protocol '{e(meta['protocol'].get('name'))}'; "
            f"confbench {e(meta.get('confbench_version', '?'))}, git {e(meta.get('git') or 'unknown')}.</p>")


def build_report(out, plot_methods=None) -> str:
    """The page's HTML text for results folder ``out`` (a pure function of its stored files)."""
    from ..results import read_results, read_statistics

    out = Path(out)
    meta, pf, sm, curves = read_results(out)
    stats = read_statistics(out)
    if "__densities__" not in curves:
        raise ConfigError(f"{out / 'curves.npz'} has no density grid; rebuild it with 'confbench summarize {out}'")
    styles = styles_of(meta, sm)
    parts = [f"<h1>confbench report — {e(out.name)}</h1>", _subtitle(meta, sm)]
    if meta.get("reldepth_simulated"):
        parts.append(f'<p class="warn">The relative-depth prior was SIMULATED ({e(SIM_NOTE)}): '
                     "prior-guided figures here do not measure a monocular network.</p>")
    parts.append(_headline(meta, sm, stats))
    parts.append("<h2 id=\"dots\">AUC of every method per (dataset, input), with its interval</h2>"
                 + dot_plot(meta, sm, stats))
    parts.append("<h2 id=\"ranking\">Ranking and per-frame AUC per (dataset, input) — click a line to open</h2>"
                 + ranking_blocks(meta, sm, pf, stats))
    parts.append("<h2 id=\"roc\">ROC curves (density vs error of the retained pixels)</h2>"
                 + roc_panels(meta, curves, sm, plot_methods)
                 + f'<p class="note">Line style per family: {family_key(styles, list(sm.method.astype(str)))}; '
                   "colours: Okabe–Ito (colour-blind-safe), black dashed = optimal. Each panel's y axis fits the curves "
                   "drawn by default; a curve switched on that rises higher is cut at the top (its AUC is in the "
                   "legend and its tooltip).</p>")
    parts.append("<h2 id=\"maps\">Confidence and error maps of the best methods</h2>" + maps_section(out, meta, sm))
    parts.append(_wide(meta, sm, stats))
    parts.append("<h2 id=\"table3\">Table III — time per megapixel of the confidence estimation alone</h2>"
                 + table3(meta, pf)
                 + _notes([f"Timing: {human(meta.get('timing') or {})}; machine: {(meta.get('machine') or {}).get('cpu', '?')}; "
                         "methods marked 'precomputed' or 'input network' are not timed."]))
    parts.append("<h2 id=\"provenance\">Provenance</h2>" + provenance(meta, out.name))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>confbench report — {e(out.name)}</title><style>{CSS}</style></head>\n<body>\n"
            + "\n".join(parts) + f"\n<script>{JS}</script>\n</body></html>\n")


def write_report(out, dest=None, plot_methods=None) -> Path:
    """Write ``<out>/report.html`` (or ``dest``) and return its path; ``plot_methods``: the
    methods the ROC panels draw by default (else each panel's best, DDCV and the optimum)."""
    out = Path(out)
    p = Path(dest) if dest else out / "report.html"
    atomic_write_text(p, build_report(out, plot_methods))
    return p
