"""ROC and confidence-map figures from a saved results folder (matplotlib, Agg).

ROC figure: one panel per (dataset, input network) that has curves (no empty panels); every
method's aggregated density-error curve plus the optimal curve (dashed black); density on x,
error of the retained pixels on y. Each method keeps ONE colour and its family's line style
across all panels (:mod:`confbench.report.style`, shared with the HTML report), the legend sits outside the axes and gives each method's AUC on that
panel, ``methods`` restricts the figure to a subset (``--plot-methods ddcv,ccnn,otb``), and the
relative-depth prior (real model or SIMULATED from GT) is named in every figure's title.
Per-frame ROC figures (one per (dataset, input, frame), from the task records) on request.
Confidence-map figures: for each saved frame (``maps/``), the input disparity, its error against
GT, the relative depth prior and the maps of that row's best methods and DDCV (``methods``: those
instead), side by side, as on the report page. PNG (+ PDF for the ROC).
"""
from __future__ import annotations

import io
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from ..atomic import atomic_write_bytes
from .ranking import map_methods
from .style import (CMAP_CONFIDENCE, CMAP_DISPARITY, CMAP_ERROR, CMAP_PRIOR, DISPARITY_PERCENTILE, ERROR_PERCENTILE,
                    display_range, method_styles, rank01)
from .tables import SIM_NOTE, display_name, method_order, reldepth_label


def _mpl():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def figure_bytes(fig, fmt: str = "png", dpi: int = 110) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi, bbox_inches="tight")
    return buf.getvalue()


def _quantized(png: bytes) -> bytes:
    """A PNG as a 256-colour palette PNG (map figures: about a quarter of the size)."""
    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB").quantize(256, method=Image.Quantize.FASTOCTREE)
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def _save(fig, path: Path, formats=("png", "pdf"), dpi: int = 130, palette: bool = False) -> List[Path]:
    paths = []
    for ext in formats:
        p = path.with_suffix("." + ext)
        data = figure_bytes(fig, ext, dpi)
        atomic_write_bytes(p, _quantized(data) if palette and ext == "png" else data)
        paths.append(p)
    return paths


def method_colours(meta: dict, labels: Sequence[str]) -> Dict[str, str]:
    """One colour per method label, fixed by the run's method order (same in every panel/figure);
    the page and the figures share :func:`confbench.report.style.method_styles`."""
    return {m: st.colour for m, st in method_styles(meta, labels).items()}


def prior_line(meta: dict) -> str:
    rd = reldepth_label(meta)
    return f"relative-depth prior: {rd}" if not meta.get("reldepth_simulated") else \
        f"relative-depth prior: {SIM_NOTE.upper()} ({rd})"


def _plot_kw(st) -> dict:
    kw = {"color": st.colour, "ls": st.mpl_linestyle, "lw": st.width * 0.75}
    if st.marker:
        kw.update(marker=st.marker, markersize=3.5, markevery=4)
    return kw


def _panels(curves: Dict[str, np.ndarray], methods: Optional[Sequence[str]]):
    panels: Dict[tuple, Dict[str, np.ndarray]] = {}
    for k, v in curves.items():
        if k.startswith("__"):
            continue
        parts = k.split("|")
        if len(parts) != 3:          # extra curves ("|bad3_curve") are not drawn here
            continue
        ds, inp, m = parts
        if methods and m != "optimal" and m not in methods:
            continue
        if v is None or not np.all(np.isfinite(v)):
            continue
        panels.setdefault((ds, inp), {})[m] = v
    return {k: v for k, v in panels.items() if any(m != "optimal" for m in v) or "optimal" in v}


def roc_figure(meta: dict, curves: Dict[str, np.ndarray], summary=None, methods: Optional[Sequence[str]] = None,
               title_extra: str = ""):
    """Return (figure, {(dataset, input): number of curves drawn})."""
    plt = _mpl()
    dens = curves["__densities__"]
    panels = _panels(curves, methods)
    keys = sorted(panels)
    styles = method_styles(meta, [m for p in panels.values() for m in p])
    n = max(len(keys), 1)
    cols = min(n, 2)
    rows = (n + cols - 1) // cols
    n_entries = max((len(p) for p in panels.values()), default=1)
    row_h = max(3.8, 0.13 * n_entries + 0.9)          # each panel's legend fits beside it
    fig, axes = plt.subplots(rows, cols, figsize=(7.4 * cols, row_h * rows + 0.5), squeeze=False)
    counts = {}
    proto = meta["protocol"]
    metric = proto.get("metric", "epe")
    ylabel = {"epe": "EPE of retained pixels (px)", "d1": "D1 rate of retained pixels"}.get(
        metric, f"bad-{proto.get('tau', 3):g} rate of retained pixels")
    aucs = {}
    if summary is not None:
        for r in summary.itertuples():
            aucs[(str(r.dataset), str(r.input), str(r.method))] = r.auc
    x0 = 1 if proto.get("density_zero") == "omit" else 0   # LAF: no density-0 point
    dens = dens[x0:]
    for ax, key in zip(axes.flat, keys):
        ms = {m: v[x0:] for m, v in panels[key].items()}
        order = method_order(meta, [m for m in ms if m != "optimal"])
        for m in order:
            a = aucs.get((key[0], key[1], m))
            lab = display_name(meta, m) + (f" (AUC {a:.3g})" if a is not None and np.isfinite(a) else "")
            ax.plot(dens, ms[m], label=lab, **_plot_kw(styles[m]))
        if "optimal" in ms:
            a = aucs.get((key[0], key[1], "optimal"))
            ax.plot(dens, ms["optimal"], **_plot_kw(styles["optimal"]),
                    label="optimal" + (f" (AUC {a:.3g})" if a is not None and np.isfinite(a) else ""))
        counts[key] = len(order) + ("optimal" in ms)
        ax.set_title(f"{key[0]} — {key[1]}", fontsize=9)
        ax.set_xlabel("density")
        ax.set_ylabel(ylabel, fontsize=8)
        ax.set_xlim(0, 1)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6.5, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0, frameon=False)
    for ax in list(axes.flat)[len(keys):]:
        fig.delaxes(ax)
    crit = {"epe": "EPE", "d1": "D1"}.get(metric, f"bad-{proto.get('tau', 3):g}")
    title = (f"density-{crit} ROC curves — protocol '{proto.get('name')}'{title_extra}\n"
             f"{prior_line(meta)}")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.45 / (row_h * rows + 0.5)))
    return fig, counts


def per_frame_roc_figures(out: Path, meta: dict, dest: Path, methods=None) -> List[Path]:
    """One ROC figure per (dataset, input, frame) from the stored task records."""
    from ..metrics.roc import density_grid
    from ..results import OPTIMAL, iter_tasks

    plt = _mpl()
    written = []
    dens = density_grid(meta["protocol"].get("density_steps", 20))
    by_frame: Dict[tuple, Dict[str, np.ndarray]] = {}
    for t, frec, mrecs in iter_tasks(out, meta):
        recs = [(OPTIMAL, frec)] + list(mrecs.items())
        for label, rec in recs:
            if rec is None or rec.status != "ok" or "curve" not in rec.curves:
                continue
            by_frame.setdefault((t["dataset"], t["input"], t["frame"]), {})[label] = np.asarray(rec.curves["curve"])
    for (ds, inp, fr), ms in sorted(by_frame.items()):
        curves = {f"{ds}|{inp}|{m}": v for m, v in ms.items()}
        curves["__densities__"] = dens
        fig, _ = roc_figure(meta, curves, None, methods, title_extra=f", frame {fr}")
        written += _save(fig, dest / "roc_frames" / f"roc_{ds}_{inp}_{fr}".replace("/", "_"), formats=("png",), dpi=90)
        plt.close(fig)
    return written


def _rank_img(values):
    v = values.astype(np.float32)
    m = np.isfinite(v)
    r = rank01(v, m)
    r[~m] = np.nan
    return r


def confmap_figure(path: Path, out: Path, meta: dict, methods=None, summary=None):
    """The figure of one saved map file: input disparity, error, prior and the maps of
    ``methods`` (default: with ``summary``, the row's best methods and DDCV, as on the report
    page; without it, every method)."""
    plt = _mpl()
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    rel = path.relative_to(out / "maps").with_suffix("")
    if not methods and summary is not None:
        methods = map_methods(meta, summary, rel.as_posix())
    confs = [f"conf/{m}" for m in methods if f"conf/{m}" in data] if methods else \
        [k for k in data if k.startswith("conf/")]
    panels = ["disparity", "error"] + (["reldepth"] if "reldepth" in data else []) + confs
    cols = 3
    rows = (len(panels) + cols - 1) // cols
    h, w = data["disparity"].shape
    fig, axes = plt.subplots(rows, cols, figsize=(4.4 * cols, 4.4 * h / w * rows + 0.8), squeeze=False)
    disp = data["disparity"].astype(np.float32)
    err = np.abs(disp - data["gt"].astype(np.float32))
    err[~data["valid"]] = np.nan
    emax = display_range(err, np.isfinite(err), ERROR_PERCENTILE)
    dmax = display_range(disp, np.isfinite(disp) & (disp > 0), DISPARITY_PERCENTILE)
    for ax, p in zip(axes.flat, panels):
        vmax = 1.0
        if p == "error":
            img, cm, t, vmax = err, CMAP_ERROR, f"|d - GT| (px, evaluated pixels; to the {ERROR_PERCENTILE}th pct)", emax
        elif p == "reldepth":
            img, cm, t = _rank_img(data[p]), CMAP_PRIOR, "relative depth rank (1 = closest)" + (
                " — SIMULATED" if meta.get("reldepth_simulated") else "")
        elif p == "disparity":
            img, cm, t, vmax = disp, CMAP_DISPARITY, "input disparity (px)", dmax
        else:
            img, cm, t = _rank_img(data[p]), CMAP_CONFIDENCE, f"confidence rank: {display_name(meta, p[5:])}"
        im = ax.imshow(img, cmap=cm, vmin=0, vmax=vmax)
        ax.set_title(t, fontsize=8)
        ax.axis("off")
        fig.colorbar(im, ax=ax, fraction=0.03)
    for ax in list(axes.flat)[len(panels):]:
        fig.delaxes(ax)
    fig.suptitle(f"{rel} — {prior_line(meta)}", fontsize=9)
    fig.tight_layout()
    return fig, rel


def confmap_figures(out: Path, meta: dict, dest: Path, methods=None, summary=None) -> List[Path]:
    plt = _mpl()
    written = []
    for f in sorted((out / "maps").rglob("*.npz")):
        fig, rel = confmap_figure(f, out, meta, methods, summary)
        written += _save(fig, dest / ("confmaps_" + "__".join(rel.parts)), formats=("png",), dpi=72, palette=True)
        plt.close(fig)
    return written


def write_plots(out, dest=None, maps: bool = True, methods: Optional[Sequence[str]] = None,
                per_frame: bool = False) -> Dict[str, object]:
    from ..results import read_results

    out = Path(out)
    meta, _, sm, curves = read_results(out)
    dest = Path(dest) if dest else out / "plots"
    fig, counts = roc_figure(meta, curves, sm, methods)
    paths = _save(fig, dest / "roc", dpi=100)
    _mpl().close(fig)
    res = {"roc": paths, "curves_per_panel": counts}
    if maps:
        res["confmaps"] = confmap_figures(out, meta, dest, methods, sm)
    if per_frame:
        res["roc_frames"] = per_frame_roc_figures(out, meta, dest, methods)
    return res
