"""Speed of the hand-crafted confidence measures on a KITTI-sized frame (375 x 1242).

For every measure it prints the time per frame and per megapixel, and the
ratio against a naive reference computed here independently:

* ``swv``  : plain NumPy over ``sliding_window_view`` of a NaN-padded map
  (nan-aware reductions), full frame, in row chunks;
* ``loop`` : a per-pixel Python loop from the formula, on a crop of rows,
  extrapolated per megapixel;
* ``edt``  : the same mask + OpenCV's exact (``DIST_MASK_PRECISE``) distance
  transform, an implementation independent of the scipy one used.

It also checks that the two agree (max |difference| on the pixels both
compute) and prints each measure's density-EPE AUC (20 steps, expected
value under random tie breaking, ``confbench.metrics.roc``) next to the
optimal AUC and the plain EPE, which a random confidence would give: a
sanity check of the orientation on real data.

Data: the KITTI devkit sample (real stereo estimate + GT + left image) from
``$CONFBENCH_SHARED/data`` (default ``../shared/data``); a synthetic frame
otherwise.  The right disparity for ``lrc`` is the left one forward-warped
(z-buffered) plus noise, since the sample has none.

Usage: ``python benchmarks/handcrafted_speed.py [--repeat 3] [--crop-rows 6]``
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings
from pathlib import Path

import cv2
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import ndimage

from confbench.frame import Inputs
from confbench.methods import get_method
from confbench.methods.handcrafted import HANDCRAFTED_METHODS, discontinuity_mask

ROOT = Path(__file__).resolve().parents[1]
R = 5  # default radius


# --------------------------------------------------------------------------- data

def load_frame():
    shared = Path(os.environ.get("CONFBENCH_SHARED", ROOT.parent / "shared")) / "data" / "kitti2015-devkit-sample"
    if (shared / "disp_est.png").exists():
        def kitti(p):
            raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED).astype(np.float32)
            return np.where(raw > 0, raw / 256.0, np.nan).astype(np.float32)

        d, gt = kitti(shared / "disp_est.png"), kitti(shared / "disp_gt.png")
        img = cv2.cvtColor(cv2.imread(str(shared / "image.png"), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        return d, gt, img, f"KITTI devkit sample ({shared})"
    rng = np.random.default_rng(0)
    H, W = 375, 1242
    y, x = np.mgrid[0:H, 0:W]
    d = (10 + 0.2 * y + 5 * (x > 600)).astype(np.float32)
    gt = d.copy()
    bad = rng.random((H, W)) < 0.1
    d[bad] += rng.normal(0, 8, bad.sum()).astype(np.float32)
    d[rng.random((H, W)) < 0.05] = np.nan
    img = rng.integers(0, 256, (H, W, 3)).astype(np.uint8)
    return d, gt, img, "synthetic 375x1242"


def forward_warp(d, seed=0):
    """Right disparity by z-buffered forward warping of the left map (+0.3 px noise)."""
    H, W = d.shape
    dr = np.full((H, W), -np.inf, np.float32)
    yy, xx = np.nonzero(np.isfinite(d))
    t = np.floor(xx - d[yy, xx] + 0.5).astype(np.int64)
    ok = (t >= 0) & (t < W)
    np.maximum.at(dr, (yy[ok], t[ok]), d[yy[ok], xx[ok]])
    dr[~np.isfinite(dr)] = np.nan
    return dr + np.random.default_rng(seed).normal(0, 0.3, dr.shape).astype(np.float32)


# --------------------------------------------------------------------------- naive references

def _windows(a, r, fill=np.nan, chunk=24):
    """Yield (row slice, window stack (rows, W, (2r+1)^2)) over a ``fill``-padded array."""
    p = np.pad(a.astype(np.float64), r, constant_values=fill)
    k = 2 * r + 1
    for y0 in range(0, a.shape[0], chunk):
        y1 = min(a.shape[0], y0 + chunk)
        w = sliding_window_view(p[y0:y1 + 2 * r], (k, k))
        yield slice(y0, y1), w.reshape(w.shape[0], w.shape[1], k * k)


def _swv(reduce):
    def ref(d, inp):
        out = np.full(d.shape, np.nan)
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            for rows, w in _windows(d, R):
                out[rows] = reduce(w, d[rows].astype(np.float64)[..., None])
        out[~np.isfinite(d)] = np.nan
        return out
    return ref


def _da(w, c):
    fin = np.isfinite(w)
    n = fin.sum(-1) - 1
    a = (np.abs(w - c) <= 1.0).sum(-1) - 1
    return np.where(n > 0, a / np.maximum(n, 1), 0.0)


def _ds(w, c):
    s = np.sort(np.floor(w + 0.5), axis=-1)  # NaN last
    fin = np.isfinite(s)
    k = fin[..., 0] + ((s[..., 1:] != s[..., :-1]) & fin[..., 1:]).sum(-1)
    return -np.log(k / fin.sum(-1))


SWV_REFS = {
    "da": _da,
    "ds": _ds,
    "mdd": lambda w, c: -np.abs(c[..., 0] - np.nanmedian(w, -1)),
    "med": lambda w, c: (np.abs(c[..., 0] - np.nanmedian(w, -1)) <= 3.0).astype(float),
    "var": lambda w, c: -np.nanvar(w, -1),
    "dvar": lambda w, c: -np.nanmean((w - c) ** 2, -1),
    "rng": lambda w, c: -(np.nanmax(w, -1) - np.nanmin(w, -1)),
}


def _loop_crop(fn):
    """Per-pixel Python reference on rows [0, n) (set by main); returns a full-size map, NaN elsewhere."""
    def ref(d, inp):
        out = np.full(d.shape, np.nan)
        H, W = d.shape
        for y in range(CROP_ROWS):
            for x in range(W):
                if math.isfinite(float(d[y, x])):
                    out[y, x] = fn(d, inp, y, x)
        return out
    return ref


def _dvm_px(d, inp, y, x):
    H, W = d.shape

    def g(dy, dx):
        def get(yy, xx):
            if 0 <= yy < H and 0 <= xx < W and math.isfinite(float(d[yy, xx])):
                return float(d[yy, xx])
            return None
        c, n, p = float(d[y, x]), get(y + dy, x + dx), get(y - dy, x - dx)
        if n is not None and p is not None:
            return (n - p) / 2
        return n - c if n is not None else (c - p if p is not None else 0.0)

    return -math.hypot(g(0, 1), g(1, 0))


def _lrc_px(d, inp, y, x):
    j = math.floor(x - float(d[y, x]) + 0.5)
    if not 0 <= j < d.shape[1]:
        return math.nan
    return -abs(float(d[y, x]) - float(inp.right_disparity[y, j]))


def _ucd_rows(d, inp):
    out = np.full(d.shape, np.nan)
    for y in range(CROP_ROWS):
        counts = {}
        for x in range(d.shape[1]):
            if math.isfinite(float(d[y, x])):
                t = math.floor(x - float(d[y, x]) + 0.5)
                counts[t] = counts.get(t, 0) + 1
        for x in range(d.shape[1]):
            if math.isfinite(float(d[y, x])):
                out[y, x] = -(counts[math.floor(x - float(d[y, x]) + 0.5)] - 1)
    return out


def _edt_ref(mask_fn):
    def ref(d, inp):
        m = mask_fn(d, inp)
        if m.any():  # OpenCV's exact transform: a second, independent implementation
            out = cv2.distanceTransform(np.where(m, 0, 1).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        else:
            out = np.full(d.shape, math.hypot(*d.shape))
        out = out.astype(np.float64)
        out[~np.isfinite(d)] = np.nan
        return out
    return ref


def _tex_ref(d, inp):
    g = cv2.cvtColor(inp.left_image, cv2.COLOR_RGB2GRAY).astype(np.float64)
    mag = np.hypot(ndimage.sobel(g, 1, mode="nearest"), ndimage.sobel(g, 0, mode="nearest")) / 8
    out = np.full(d.shape, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for rows, w in _windows(mag, R):
            out[rows] = np.nanmean(w, -1)
    out[~np.isfinite(d)] = np.nan
    return out


CROP_ROWS = 6


def build_refs(ndisp):
    refs = {n: ("swv", _swv(f)) for n, f in SWV_REFS.items()}
    refs["dvm"] = ("loop", _loop_crop(_dvm_px))
    refs["db"] = ("loop", _loop_crop(lambda d, i, y, x: min(x, y, d.shape[1] - 1 - x, d.shape[0] - 1 - y)))
    refs["dlb"] = ("loop", _loop_crop(lambda d, i, y, x: min(x, ndisp)))
    refs["lrc"] = ("loop", _loop_crop(_lrc_px))
    refs["ucd"] = ("loop", _ucd_rows)
    refs["dtd"] = ("edt", _edt_ref(lambda d, i: discontinuity_mask(d, 1.0)))
    refs["dte"] = ("edt", _edt_ref(lambda d, i: cv2.Canny(cv2.cvtColor(i.left_image, cv2.COLOR_RGB2GRAY),
                                                          50, 150) > 0))
    refs["tex"] = ("swv", _tex_ref)
    return refs


# --------------------------------------------------------------------------- main

def timed(fn, repeat):
    ts = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), out


def epe_auc(conf, d, gt):
    """Density-EPE AUC (px) of ``conf`` on pixels with GT and a prediction; NaN confidence = lowest."""
    from confbench.metrics.roc import auc, optimal_curve, roc_curve

    m = np.isfinite(gt) & np.isfinite(d)
    err = np.abs(d[m] - gt[m]).astype(np.float64)
    c = np.where(np.isfinite(conf[m]), conf[m], -np.inf)
    return auc(roc_curve(err, c, ties="exact")), auc(optimal_curve(err)), float(err.mean())


def main(argv=None):
    global CROP_ROWS
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--crop-rows", type=int, default=6, help="rows for the per-pixel Python references")
    ap.add_argument("--no-ref", action="store_true", help="skip the naive references")
    args = ap.parse_args(argv)
    CROP_ROWS = args.crop_rows

    d, gt, img, what = load_frame()
    H, W = d.shape
    mp = H * W / 1e6
    ndisp = int(math.ceil(np.nanmax(d)))
    inp = Inputs(disparity=d, right_disparity=forward_warp(d), left_image=img, ndisp=ndisp)
    refs = build_refs(ndisp)
    print(f"frame: {what}, {H}x{W} = {mp:.3f} MP, valid {np.isfinite(d).mean():.1%}; "
          f"radius {R}; best of {args.repeat}; numba kernels serial (one core)")
    print(f"{'method':6s} {'first ms':>9s} {'ms/frame':>9s} {'ms/MP':>9s} | {'ref':4s} {'ref ms/MP':>10s} "
          f"{'speedup':>8s} {'max|diff|':>10s} | EPE-AUC px (optimal, EPE)")
    for name in HANDCRAFTED_METHODS:
        m = get_method(name)
        t0 = time.perf_counter()
        m(inp)
        first = time.perf_counter() - t0
        t, conf = timed(lambda: m(inp), args.repeat)
        line = f"{name:6s} {first * 1e3:9.1f} {t * 1e3:9.1f} {t * 1e3 / mp:9.1f} | "
        if not args.no_ref and name in refs:
            kind, ref = refs[name]
            t1 = time.perf_counter()
            r = ref(d, inp)
            tr = time.perf_counter() - t1
            rmp = (CROP_ROWS * W / 1e6) if kind == "loop" else mp
            both = np.isfinite(r) & np.isfinite(conf)
            nan_mismatch = int((np.isnan(r) != np.isnan(conf))[:CROP_ROWS if kind == "loop" else H].sum())
            diff = float(np.abs(r[both] - conf[both]).max()) if both.any() else float("nan")
            line += (f"{kind:4s} {tr * 1e3 / rmp:10.1f} {tr / rmp / (t / mp):8.1f} {diff:10.2e}"
                     + (f" ({nan_mismatch} NaN mismatches)" if nan_mismatch else "") + " | ")
        else:
            line += f"{'-':4s} {'':10s} {'':8s} {'':10s} | "
        if gt is not None:
            a, opt, epe = epe_auc(conf, d, gt)
            line += f"{a:.3f} ({opt:.3f}, {epe:.3f})"
        print(line, flush=True)


if __name__ == "__main__":
    sys.exit(main())
