"""ROC and confidence-map figures from a saved results folder (matplotlib, Agg).

ROC figure: one panel per (dataset, input network); every method's aggregated
density-error curve plus the optimal curve (dashed black); density on x,
mean error of the retained pixels on y. Written as PNG and PDF.
Confidence-map figures: for each saved frame (``maps/``), the input disparity,
its error against GT, the relative depth prior and every method's map.
"""
from __future__ import annotations

import io
from pathlib import Path
from typing import Dict, List

import numpy as np

from ..atomic import atomic_write_bytes
from .tables import SIM_NOTE, method_order


def _mpl():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path, formats=("png", "pdf"), dpi: int = 130) -> List[Path]:
    paths = []
    for ext in formats:
        buf = io.BytesIO()
        fig.savefig(buf, format=ext, dpi=dpi, bbox_inches="tight")
        p = path.with_suffix("." + ext)
        atomic_write_bytes(p, buf.getvalue())
        paths.append(p)
    return paths


def roc_figure(meta: dict, curves: Dict[str, np.ndarray]):
    """Return (figure, number of method curves per panel)."""
    plt = _mpl()
    dens = curves["__densities__"]
    panels: Dict[tuple, Dict[str, np.ndarray]] = {}
    for k, v in curves.items():
        if k.startswith("__"):
            continue
        ds, inp, m = k.split("|", 2)
        panels.setdefault((ds, inp), {})[m] = v
    keys = sorted(panels)
    n = max(len(keys), 1)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.6 * rows), squeeze=False)
    counts = {}
    metric = meta["protocol"].get("metric", "epe")
    ylabel = "EPE of retained pixels (px)" if metric == "epe" else f"bad-{meta['protocol'].get('tau', 3)} rate"
    for ax, key in zip(axes.flat, keys):
        ms = panels[key]
        order = method_order(meta, [m for m in ms if m != "optimal"])
        cmap = plt.get_cmap("tab20" if len(order) > 10 else "tab10")
        for i, m in enumerate(order):
            fam = meta.get("methods", {}).get(m, {}).get("family", "")
            # the paper's methods stand out; the hand-crafted family is drawn thin and dotted
            style = {"prior-guided": ("-", 2.2), "learned-onnx": ("-", 1.5), "precomputed": ("-", 1.5)}.get(fam, (":", 1.0))
            ax.plot(dens, ms[m], color=cmap(i % cmap.N), ls=style[0], lw=style[1], label=m)
        if "optimal" in ms:
            ax.plot(dens, ms["optimal"], "k--", lw=1.6, label="optimal")
        counts[key] = len(order) + ("optimal" in ms)
        ax.set_title(f"{key[0]} — {key[1]}", fontsize=9)
        ax.set_xlabel("density")
        ax.set_ylabel(ylabel)
        ax.set_xlim(0, 1)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    title = f"density-{metric.upper()} ROC curves — protocol '{meta['protocol'].get('name')}'"
    if meta.get("reldepth_simulated"):
        title += f"\n({SIM_NOTE.upper()})"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig, counts


def confmap_figures(out: Path, meta: dict, dest: Path) -> List[Path]:
    plt = _mpl()
    written = []
    for f in sorted((out / "maps").rglob("*.npz")):
        with np.load(f) as z:
            data = {k: z[k] for k in z.files}
        confs = [k for k in data if k.startswith("conf/")]
        panels = ["disparity", "error"] + (["reldepth"] if "reldepth" in data else []) + confs
        cols = 4
        rows = (len(panels) + cols - 1) // cols
        fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.4 * rows), squeeze=False)
        err = np.abs(data["disparity"].astype(np.float32) - data["gt"].astype(np.float32))
        err[~data["valid"]] = np.nan
        for ax, p in zip(axes.flat, panels):
            if p == "error":
                img, cm, t = err, "hot", "|d - GT| (px, valid pixels)"
            elif p == "reldepth":
                img, cm, t = data[p], "magma", "relative depth (larger = closer)" + (" — SIMULATED" if meta.get("reldepth_simulated") else "")
            elif p == "disparity":
                img, cm, t = data[p], "jet", "input disparity (px)"
            else:
                img, cm, t = data[p].astype(np.float32), "viridis", p[5:]
            im = ax.imshow(img, cmap=cm)
            ax.set_title(t, fontsize=8)
            ax.axis("off")
            fig.colorbar(im, ax=ax, fraction=0.03)
        for ax in list(axes.flat)[len(panels):]:
            ax.axis("off")
        rel = f.relative_to(out / "maps").with_suffix("")
        fig.suptitle(str(rel), fontsize=9)
        fig.tight_layout()
        written += _save(fig, dest / ("confmaps_" + "__".join(rel.parts)), formats=("png",), dpi=72)
        plt.close(fig)
    return written


def write_plots(out, dest=None, maps: bool = True) -> Dict[str, object]:
    from ..run import read_results

    out = Path(out)
    meta, _, _, curves = read_results(out)
    dest = Path(dest) if dest else out / "plots"
    fig, counts = roc_figure(meta, curves)
    paths = _save(fig, dest / "roc")
    _mpl().close(fig)
    res = {"roc": paths, "curves_per_panel": counts}
    if maps:
        res["confmaps"] = confmap_figures(out, meta, dest)
    return res
