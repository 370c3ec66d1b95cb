"""Side-by-side maps of the saved frames (``maps/``): the input disparity, its error against GT,
the relative-depth prior and the confidence of the best methods of that (dataset, input) row
(plus DDCV), small JPEG images inline (a few tens of kB each).

Confidence is shown as its rank among the frame's pixels (bright = more confident), so maps of
methods with different scales compare; the error map is clipped at its 95th percentile (stated
under it). Pixels without GT are grey in the error map.
"""
from __future__ import annotations

import base64
import io
from pathlib import Path
from typing import Dict, List

import numpy as np

from .html_base import auc_decimals, e, num
from .ranking import best_and_ddcv, groups, task_of
from .style import (CMAP_CONFIDENCE, CMAP_DISPARITY, CMAP_ERROR, CMAP_PRIOR, DISPARITY_PERCENTILE, ERROR_PERCENTILE,
                    display_range, rank01)
from .tables import display_name

#: width of the stored images (px)
MAP_WIDTH = 320
JPEG_QUALITY = 78
GREY = np.array([0.82, 0.82, 0.82])


def _jpeg(rgb: np.ndarray) -> str:
    from PIL import Image

    img = Image.fromarray((np.clip(rgb, 0, 1) * 255).astype(np.uint8))
    h = max(1, round(img.height * MAP_WIDTH / img.width))
    if img.width > MAP_WIDTH:
        img = img.resize((MAP_WIDTH, h), Image.BOX)
    buf = io.BytesIO()
    img.save(buf, format="JPEG", quality=JPEG_QUALITY, optimize=True)
    return "data:image/jpeg;base64," + base64.b64encode(buf.getvalue()).decode()


def _colour(values: np.ndarray, mask: np.ndarray, cmap: str, lo: float, hi: float) -> np.ndarray:
    from matplotlib import colormaps

    v = np.clip((np.nan_to_num(values, nan=lo) - lo) / ((hi - lo) or 1.0), 0, 1)
    rgb = colormaps[cmap](v)[..., :3]
    rgb[~mask] = GREY
    return rgb


def _figure(src: str, caption: str) -> str:
    return f'<figure class="map"><img alt="{e(caption)}" src="{src}"><figcaption>{caption}</figcaption></figure>'


def _frame_maps(meta, data: Dict[str, np.ndarray], methods: List[str], aucs, dec, ds, inp) -> List[str]:
    disp = data["disparity"].astype(np.float32)
    valid = data["valid"].astype(bool)
    dmask = np.isfinite(disp) & (disp > 0)
    figs = []
    dhi = display_range(disp, dmask, DISPARITY_PERCENTILE)
    figs.append(_figure(_jpeg(_colour(disp, dmask, CMAP_DISPARITY, 0.0, dhi)), "input disparity"))
    err = np.abs(disp - data["gt"].astype(np.float32))
    emask = valid & np.isfinite(err)
    ehi = display_range(err, emask, ERROR_PERCENTILE)
    figs.append(_figure(_jpeg(_colour(err, emask, CMAP_ERROR, 0.0, ehi)),
                        f"error |d − GT|, 0 to {ehi:.2f} px ({ERROR_PERCENTILE}th percentile)"))
    if "reldepth" in data:
        rd = data["reldepth"].astype(np.float32)
        m = np.isfinite(rd)
        sim = " — SIMULATED" if meta.get("reldepth_simulated") else ""
        figs.append(_figure(_jpeg(_colour(rank01(rd, m), m, CMAP_PRIOR, 0, 1)), f"relative-depth prior{sim}"))
    for m in methods:
        c = data.get(f"conf/{m}")
        if c is None:
            continue
        c = c.astype(np.float32)
        mk = np.isfinite(c)
        cap = (f"{e(display_name(meta, m))}: confidence rank "
               f"(AUC {num(aucs.get(m), dec, 'auc', ds=ds, inp=inp, m=m)})")
        figs.append(_figure(_jpeg(_colour(rank01(c, mk), mk, CMAP_CONFIDENCE, 0, 1)), cap))
    return figs


def maps_section(out: Path, meta: dict, sm, max_frames: int = 24) -> str:
    """The maps of up to ``max_frames`` saved frames, in the run's (dataset, input) order."""
    d = Path(out) / "maps"
    files = sorted(d.rglob("*.npz")) if d.is_dir() else []
    if not files:
        return '<p class="note">No frame maps in this folder (maps/ is empty: the run had save_maps = 0).</p>'
    dec = auc_decimals(meta)
    by_group = {(ds, inp): g for ds, inp, g in groups(sm)}
    placed = []
    for f in files:
        rel = f.relative_to(d).with_suffix("").as_posix()
        w = task_of(meta, rel)
        if w is not None and (w[0], w[1]) in by_group:
            placed.append((list(by_group).index((w[0], w[1])), rel, f, w))
    placed.sort(key=lambda x: (x[0], x[1]))
    parts = []
    for _, rel, f, (ds, inp, fr) in placed[:max_frames]:
        g = by_group[(ds, inp)]
        show = best_and_ddcv(meta, g)
        with np.load(f) as z:
            data = {k: z[k] for k in z.files}
        aucs = dict(zip(g.method.astype(str), g.auc))
        figs = _frame_maps(meta, data, show, aucs, dec, ds, inp)
        parts.append(f'<h3>{e(ds)} / {e(inp)} — frame {e(fr)}</h3><div class="maps">{"".join(figs)}</div>')
    if len(placed) > max_frames:
        parts.append(f'<p class="note">{len(placed) - max_frames} more saved frame(s) not shown '
                     f'(confbench plot RUN draws them all).</p>')
    key = ('<p class="note">Colours: disparity magma (bright = larger), error inferno (black = 0), prior cividis '
           "(rank, bright = closer), confidence viridis (rank among the frame's pixels, yellow = most confident); "
           "grey = no value.</p>")
    return key + "\n".join(parts)
