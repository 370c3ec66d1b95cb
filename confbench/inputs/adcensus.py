"""AD-Census matcher with optional SGM: an input that exposes its cost volumes.

Inputs ``adcensus`` (local: AD-Census cost + box aggregation + WTA) and
``adcensus-sgm`` (the same cost + semi-global aggregation) produce the
disparity to be judged **and** the left / right cost volumes the
cost-curve confidence measures (:mod:`confbench.methods.cost_measures`) read.

Pipeline (every parameter overridable; defaults in brackets)
------------------------------------------------------------
1. Census transform of the grey image (``cv2.COLOR_RGB2GRAY``) on a
   ``census_width`` x ``census_height`` window [9 x 7, as in Mei et al.,
   "On building an accurate stereo matching system on graphics hardware",
   ICCVW 2011, the AD-Census of the CCNN / LGC papers], centre excluded, bit set where the
   neighbour is darker than the centre, replicate border.
2. Per-pixel cost of left (y, x) vs right (y, x - d)::

       C = (1 - exp(-hamming / lambda_census)) + (1 - exp(-AD / lambda_ad))

   with AD the mean over the 3 RGB channels of the absolute difference
   [lambda_census 30, lambda_ad 10 (Mei et al.)]; C in [0, 2).
3. Aggregation: mean over a (2r+1)^2 box [``box_radius`` 2, 5 x 5], clipped to the
   disparity slice's defined cells (no padding value enters a mean).
4. ``adcensus-sgm`` only: SGM (Hirschmueller, PAMI 2008) on the aggregated cost over
   ``paths`` 8 (or 4) directions with constant penalties [``p1`` 0.5, ``p2`` 1.5, in cost units;
   confbench's defaults, no intensity-adaptive P2]; the volume is the **mean** over
   paths (so it stays on the scale of step 3: about [0, 2 + p2]).
5. WTA: the smallest d of minimal cost; ``subpixel`` [True]: parabola through
   d1 - 1, d1, d1 + 1 (offset clipped to +-0.5). Disparity <= 0 -> NaN.
   The right-view disparity is the WTA of the right-view volume.

Search range ``num_disparities`` D: the frame's ``ndisp`` when the dataset
gives one (rounded up to an integer), else ``default_disparities`` [192];
capped at width - 1. Volumes: float32 (D, H, W), see
:class:`confbench.frame.Inputs`: ``[d, y, x]`` = cost of left (y, x) vs right
(y, x - d); right volume: right (y, x) vs left (y, x + d); +inf where the
partner pixel leaves the image. For the local matcher the right volume is
*exactly* the left one re-indexed (``R[d, y, x] = L[d, y, x + d]``, the box
windows coincide); with SGM it is aggregated separately (paths differ).

Memory (KITTI 375 x 1242, D = 192: one volume = 358 MB): local matcher: the
left volume (+ the right volume when requested); SGM: one per-pixel cost buffer,
the aggregated left and right volumes. Working buffers beyond that are per
row or per slice (a few MB). ``benchmarks/cost_measures_speed.py`` prints peak RSS.

Kernels (issue #24, all bitwise equal to the kernels they replaced, which stay in
:mod:`confbench.inputs.adcensus_kernels` as the tests' reference, ``tests/test_adcensus_fast.py``):
census by ``census_padded`` (replicate-padded image, neighbour by neighbour over contiguous x),
raw costs by ``raw_costs_table`` (planar channels, one combined float32 table lut_ham[h] +
lut_ad[s], vectorised index loop), the vertical and diagonal SGM paths by
``sgm_vertical_fused`` (all paths of a row in one loop, each path's minimum kept on the fly), the
horizontal paths by ``sgm_horizontal_row`` between ``cv2.transpose`` calls (``_horizontal``), the
box mean's division by ``divide_by_counts``; the self-matching measures read the offset +t volume
only (``self_matching_pos``: the -t one is it re-indexed). Outputs are unchanged, so the cache key's
version stays 1.

Caching: like ``sgbm`` -- the disparities (left, right) are cached on disk
(:mod:`confbench.inputs.cache`); the volumes are not. When the caller asks for a
cost volume (``provide(..., needs={"cost_volume", ...})``) the whole matcher runs
again and the disparity returned is the one of *that* run (and is written to the
cache), so a volume never travels with a disparity it did not produce.
"""
from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Dict, Optional

import cv2
import numpy as np

from ..errors import ConfigError, InputError
from ..frame import Frame
from . import adcensus_kernels as _k
from .base import INPUTS, InputMaps, InputSource

KINDS = ("adcensus", "adcensus-sgm")
#: D when the frame has no ``ndisp``
DEFAULT_DISPARITIES = 192
VOLUME_NEEDS = ("cost_volume", "right_cost_volume")

_DEFAULTS: Dict[str, Any] = dict(num_disparities=None, default_disparities=DEFAULT_DISPARITIES,
                                 census_width=9, census_height=7, lambda_census=30.0, lambda_ad=10.0,
                                 box_radius=2, subpixel=True, threads=1)
_SGM_DEFAULTS: Dict[str, Any] = dict(paths=8, p1=0.5, p2=1.5)

_PATHS = {4: [(0, 1), (0, -1), (1, 0), (-1, 0)],
          8: [(0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)]}


def defaults(kind: str) -> Dict[str, Any]:
    """The default parameters of input kind ``kind`` (``adcensus`` or ``adcensus-sgm``)."""
    if kind not in KINDS:
        from ..errors import UnknownNameError
        raise UnknownNameError("AD-Census input kind", kind, KINDS)
    p = dict(_DEFAULTS)
    if kind == "adcensus-sgm":
        p.update(_SGM_DEFAULTS)
    return p


def resolve_params(kind: str, width: int, ndisp: Optional[float] = None,
                   params: Optional[dict] = None) -> Dict[str, Any]:
    """Complete, validated parameters for an image ``width`` pixels wide (unknown keys raise)."""
    p = defaults(kind)
    params = dict(params or {})
    unknown = sorted(set(params) - set(p))
    if unknown:
        raise ConfigError(f"input '{kind}': unknown parameter(s) {unknown}; known: {sorted(p)}")
    p.update(params)
    for key in ("census_width", "census_height"):
        v = p[key]
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1 or v % 2 == 0:
            raise ConfigError(f"input '{kind}': {key} must be an odd integer >= 1, got {v!r}")
    if p["census_width"] * p["census_height"] - 1 > 63:
        raise ConfigError(f"input '{kind}': census window {p['census_width']}x{p['census_height']} has more "
                          "than 63 neighbours (64-bit codes); use a smaller window")
    for key in ("lambda_census", "lambda_ad"):
        if not float(p[key]) > 0:
            raise ConfigError(f"input '{kind}': {key} must be > 0, got {p[key]!r}")
    if int(p["box_radius"]) < 0:
        raise ConfigError(f"input '{kind}': box_radius must be >= 0, got {p['box_radius']!r}")
    if int(p["threads"]) < 1:
        raise ConfigError(f"input '{kind}': threads must be >= 1, got {p['threads']!r}")
    if kind == "adcensus-sgm":
        if int(p["paths"]) not in _PATHS:
            raise ConfigError(f"input 'adcensus-sgm': paths must be 4 or 8, got {p['paths']!r}")
        if not (0 <= float(p["p1"]) <= float(p["p2"])):
            raise ConfigError(f"input 'adcensus-sgm': need 0 <= p1 <= p2, got p1={p['p1']}, p2={p['p2']}")
    if p["num_disparities"] is None:
        nd = int(math.ceil(float(ndisp))) if ndisp is not None and ndisp > 0 else int(p["default_disparities"])
    else:
        nd = int(p["num_disparities"])
    if nd < 2:
        raise ConfigError(f"input '{kind}': num_disparities must be >= 2, got {nd}")
    p["num_disparities"] = int(max(2, min(nd, int(width) - 1)))
    return p


def _luts(p):
    nbits = p["census_width"] * p["census_height"] - 1
    ham = (1.0 - np.exp(-np.arange(nbits + 1, dtype=np.float64) / float(p["lambda_census"]))).astype(np.float32)
    ad = (1.0 - np.exp(-(np.arange(3 * 255 + 1, dtype=np.float64) / 3.0) / float(p["lambda_ad"]))).astype(np.float32)
    return ham, ad


def _bands(n: int, parts: int):
    parts = max(1, min(parts, n))
    edges = np.linspace(0, n, parts + 1).astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def _parallel(pool, fn, n, parts, *args):
    """Run ``fn(*args, a, b)`` over ``parts`` bands of range(n) (on the pool when there is one)."""
    bands = _bands(n, parts)
    if pool is None or len(bands) == 1:
        for a, b in bands:
            fn(*args, a, b)
        return
    for f in [pool.submit(fn, *args, a, b) for a, b in bands]:
        f.result()


def _prepare(img, which: str) -> np.ndarray:
    img = np.asarray(img)
    if img.dtype != np.uint8:
        raise InputError(f"adcensus: {which} image must be uint8, got {img.dtype}")
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"adcensus: {which} image must be (H, W, 3) RGB or (H, W) grey, got shape {img.shape}")
    return np.ascontiguousarray(img)


def _census(gray, half_w, half_h, pool=None, threads=1):
    """Census codes of ``gray`` (bitwise ``adcensus_kernels.census``) by the vectorised kernel."""
    pad = cv2.copyMakeBorder(gray, half_h, half_h, half_w, half_w, cv2.BORDER_REPLICATE)
    out = np.empty(gray.shape, np.uint64)
    _parallel(pool, lambda a, b: _k.census_padded(pad, half_w, half_h, a, b, out), gray.shape[0],
              threads * 4 if threads > 1 else 1)
    return out


def _lut2(luts) -> np.ndarray:
    """The combined table of ``raw_costs_table``: lut2[h * AD_COLUMNS + s] = lut_ham[h] + lut_ad[s]
    (float32 + float32: the reference kernel's own sum), +inf in the unused columns."""
    ham, ad = luts
    lut2 = np.full((ham.size, _k.AD_COLUMNS), np.inf, np.float32)
    lut2[:, :ad.size] = ham[:, None] + ad[None, :]
    return lut2.ravel()


def _planar(left, right):
    """int32 (3, H, W) channel planes of both images (one array when ``right is left``)."""
    lp = np.ascontiguousarray(np.moveaxis(left, 2, 0), dtype=np.int32)
    return lp, (lp if right is left else np.ascontiguousarray(np.moveaxis(right, 2, 0), dtype=np.int32))


def _raw(left, right, cl, cr, luts, D, right_view, pool, threads, out=None):
    """Raw AD-Census volume: ``adcensus_kernels.raw_costs_table`` (bitwise ``raw_costs``, the
    tests' reference) on planar channels and the combined table of ``luts``, in row bands."""
    H, W = left.shape[:2]
    if out is None:
        out = np.empty((D, H, W), np.float32)
    lut2 = _lut2(luts)
    lp, rp = _planar(left, right)
    _parallel(pool, lambda a, b: _k.raw_costs_table(lp, rp, cl, cr, lut2, out, a, b, right_view),
              H, threads * 4 if threads > 1 else 1)
    return out


def _clipped_counts(n: int, r: int) -> np.ndarray:
    """Number of cells of a radius-r window centred at 0..n-1 inside [0, n)."""
    i = np.arange(n)
    return (np.minimum(i + r, n - 1) - np.maximum(i - r, 0) + 1).astype(np.float32)


def _box_slice(vol, d, radius, right_view, ry, cx, buf) -> None:
    """In place: slice ``vol[d]`` -> its box mean (see :func:`box_mean_slices`); ``ry`` / ``cx``: the
    clipped counts of the rows / of the W columns, ``buf``: float32 (H, W) scratch for the sums."""
    W = vol.shape[2]
    w = W - d
    if w <= 0:
        return
    k = 2 * radius + 1
    sub = vol[d, :, :w] if right_view else vol[d, :, d:]
    s = cv2.boxFilter(sub, -1, (k, k), dst=buf[:, :w], normalize=False, borderType=cv2.BORDER_CONSTANT)
    cw = cx if w == W else _clipped_counts(w, radius)
    _k.divide_by_counts(s, ry, cw, sub)


def box_mean_slices(vol: np.ndarray, radius: int, d0: int, d1: int, right_view: bool) -> None:
    """In place: each slice ``vol[d]`` (d0 <= d < d1) -> mean over a (2r+1)^2 window.

    The window is clipped to the slice's defined rectangle (columns x >= d for
    the left view, x <= W-1-d for the right view, all rows): the mean is over the
    defined cells only; undefined cells stay +inf. Window sums by
    ``cv2.boxFilter`` (float32, zero outside the rectangle), divided by the
    clipped cell count (``adcensus_kernels.divide_by_counts``).
    """
    D, H, W = vol.shape
    ry, cx = _clipped_counts(H, radius), _clipped_counts(W, radius)
    buf = np.empty((H, W), np.float32)
    for d in range(d0, d1):
        _box_slice(vol, d, radius, right_view, ry, cx, buf)


def _box(vol, radius, right_view, pool, threads):
    if radius > 0:
        _parallel(pool, lambda a, b: box_mean_slices(vol, radius, a, b, right_view),
                  vol.shape[0], threads * 4 if threads > 1 else 1)
    return vol


def _sgm(C, p, pool, threads):
    """Mean over paths of the SGM path costs of C (a new volume).

    The two horizontal paths run in row bands (on the pool); the vertical and
    diagonal paths sweep the rows down, then up, adding to the same volume.
    """
    D, H, W = C.shape
    P1, P2 = np.float32(p["p1"]), np.float32(p["p2"])
    diag = int(p["paths"]) == 8
    scale = np.float32(1.0 / int(p["paths"]))
    S = np.empty_like(C)
    _parallel(pool, lambda a, b: _horizontal(C, S, P1, P2, scale, a, b), H, threads)
    _vertical(C, S, P1, P2, 1, diag, scale, pool, threads)
    _vertical(C, S, P1, P2, -1, diag, scale, pool, threads)
    return S


def _horizontal(C, S, P1, P2, scale, y0, y1):
    """Rows y0:y1 of the two horizontal paths, ``adcensus_kernels.sgm_horizontal`` (bitwise: the same
    recurrence, ``sgm_horizontal_row``, on the same values) with the row's (D, W) <-> (W, D)
    transposes by ``cv2.transpose`` (SIMD; the kernel's element-by-element transposes were half of
    its time)."""
    D, H, W = C.shape
    ct = np.empty((W, D), np.float32)
    acc = np.empty((W, D), np.float32)
    prev = np.full(D + 2, np.inf, np.float32)
    cur = np.full(D + 2, np.inf, np.float32)
    for y in range(y0, y1):
        cv2.transpose(C[:, y, :], ct)
        _k.sgm_horizontal_row(ct, acc, P1, P2, scale, prev, cur)
        out = S[:, y, :]
        r = cv2.transpose(acc, out)
        if not np.shares_memory(r, out):  # OpenCV made its own array: copy it in
            out[...] = r


#: rows between two refreshes of a column band's halo (= the halo's width, in columns)
VERTICAL_HALO = 32


def _vertical(C, S, P1, P2, dy, diag, scale, pool, threads, halo=VERTICAL_HALO):
    """S += the vertical (+ diagonal) paths of one sweep (``dy`` = +1 down, -1 up), bitwise
    ``sgm_vertical_fused``. With a pool and ``threads`` > 1 the columns are cut into one band per
    thread, each computed with ``halo`` extra columns on a cut side (``sgm_vertical_band``) for
    ``halo`` rows at a time, after which the halo columns are refreshed from the band that owns
    them (a diagonal path carries a cut's effect one column per row: the owned columns stay exact)."""
    D, H, W = C.shape
    if pool is None or threads < 2 or W < 2 * halo * threads:
        _k.sgm_vertical_fused(C, S, P1, P2, dy, diag, scale)  # bitwise sgm_vertical (tests), one loop per row
        return
    npath = 3 if diag else 1
    own = _bands(W, threads)
    ext = [(max(0, a - halo), min(W, b + halo)) for a, b in own]
    state = [(np.empty((npath, D, e1 - e0), np.float32), np.empty((npath, e1 - e0), np.float32)) for e0, e1 in ext]
    y, left, first = (0 if dy > 0 else H - 1), H, True
    while left > 0:
        n = min(halo, left)

        def run(i, y=y, n=n, first=first):
            (e0, e1), (o0, o1) = ext[i], own[i]
            _k.sgm_vertical_band(C, S, P1, P2, dy, diag, scale, e0, e1, o0, o1, y, n, first, *state[i])
        for f in [pool.submit(run, i) for i in range(len(own))]:
            f.result()
        y, left, first = y + dy * n, left - n, False
        for i, ((e0, e1), (o0, o1)) in enumerate(zip(ext, own)):
            for j, (a, b) in ((i - 1, (e0, o0)), (i + 1, (o1, e1))):
                if 0 <= j < len(own) and b > a:
                    src = ext[j][0]
                    for arr_i, arr_j in zip(state[i], state[j]):
                        arr_i[..., a - e0:b - e0] = arr_j[..., a - src:b - src]


def _wta(vol, subpixel, pool, threads):
    D, H, W = vol.shape
    out = np.empty((H, W), np.float32)
    _parallel(pool, lambda a, b: _k.wta_subpixel(vol, a, b, bool(subpixel), out), H, threads)
    return out


def compute_adcensus(left, right, kind: str = "adcensus", ndisp: Optional[float] = None,
                     params: Optional[dict] = None, with_right: bool = True,
                     left_volume: bool = True, right_volume: bool = True) -> InputMaps:
    """Run the AD-Census matcher (``kind`` ``"adcensus"`` or ``"adcensus-sgm"``) on a rectified pair.

    ``left``, ``right``: uint8 (H, W, 3) RGB (or (H, W) grey). Returns
    :class:`InputMaps` with the float32 disparity (NaN invalid), the
    right-view disparity when ``with_right``, and the left / right cost
    volumes when ``left_volume`` / ``right_volume`` (None otherwise, so
    their memory is freed as soon as possible).
    """
    L, R = _prepare(left, "left"), _prepare(right, "right")
    if L.shape != R.shape:
        raise InputError(f"adcensus: left {L.shape} and right {R.shape} images differ in size")
    H, W = L.shape[:2]
    if W < 3:
        raise InputError(f"adcensus: image {W}x{H} is too narrow to match")
    p = resolve_params(kind, W, ndisp, params)
    D, threads = p["num_disparities"], int(p["threads"])
    luts = _luts(p)
    gl = cv2.cvtColor(L, cv2.COLOR_RGB2GRAY)
    gr = cv2.cvtColor(R, cv2.COLOR_RGB2GRAY)
    hw, hh = p["census_width"] // 2, p["census_height"] // 2
    pool = ThreadPoolExecutor(max_workers=threads) if threads > 1 else None
    try:
        cl, cr = _census(gl, hw, hh, pool, threads), _census(gr, hw, hh, pool, threads)
        radius = int(p["box_radius"])
        need_right = with_right or right_volume
        if kind == "adcensus":
            vol = _box(_raw(L, R, cl, cr, luts, D, False, pool, threads), radius, False, pool, threads)
            disp = _wta(vol, p["subpixel"], pool, threads)
            rvol, rdisp = None, None
            if need_right:
                rvol = np.empty_like(vol)
                _parallel(pool, lambda a, b: _k.left_to_right_volume(vol, rvol, a, b), D, threads)
                rdisp = _wta(rvol, p["subpixel"], pool, threads) if with_right else None
            if not left_volume:
                vol = None
            if not right_volume:
                rvol = None
        else:
            raw = _box(_raw(L, R, cl, cr, luts, D, False, pool, threads), radius, False, pool, threads)
            vol = _sgm(raw, p, pool, threads)
            disp = _wta(vol, p["subpixel"], pool, threads)
            if not left_volume:
                vol = None
            rvol, rdisp = None, None
            if need_right:
                raw = _box(_raw(L, R, cl, cr, luts, D, True, pool, threads, out=raw), radius, True, pool, threads)
                rvol = _sgm(raw, p, pool, threads)
                del raw
                rdisp = _wta(rvol, p["subpixel"], pool, threads) if with_right else None
                if not right_volume:
                    rvol = None
            else:
                del raw
    finally:
        if pool is not None:
            pool.shutdown()
    return InputMaps(disparity=disp, right_disparity=rdisp, cost_volume=vol, right_cost_volume=rvol)


def self_matching_pos(img, max_offset: int, params: Optional[dict] = None, threads: int = 1) -> np.ndarray:
    """Left-left (self) AD-Census cost volume of one image at offsets 0..``max_offset``: float32
    (T+1, H, W), ``pos[t, y, x]`` = cost of (y, x) vs (y, x - t) of the *same* image (cost units,
    about [0, 2)), +inf where x - t < 0. Same census / AD / box pipeline (``params`` as for the
    ``adcensus`` input, no SGM), used by the distinctiveness measures (DTS, DSM, SAMM).

    The offset -t curve is this one re-indexed, ``neg[t, y, x] = pos[t, y, x + t]`` (the cost is
    symmetric and the box window of slice t covers the same cells; bitwise, tested), so the
    measures read ``pos`` only. ``threads``: row bands / slices on a thread pool."""
    I = _prepare(img, "self-matching")
    H, W = I.shape[:2]
    p = resolve_params("adcensus", W, None, {k: v for k, v in (params or {}).items()})
    T = int(max(1, min(int(max_offset), W - 1)))
    luts = _luts(p)
    g = cv2.cvtColor(I, cv2.COLOR_RGB2GRAY)
    threads = max(1, int(threads))
    pool = ThreadPoolExecutor(max_workers=threads) if threads > 1 else None
    try:
        c = _census(g, p["census_width"] // 2, p["census_height"] // 2, pool, threads)
        return _box(_raw(I, I, c, c, luts, T + 1, False, pool, threads), int(p["box_radius"]), False, pool, threads)
    finally:
        if pool is not None:
            pool.shutdown()


def self_matching_volumes(img, max_offset: int, params: Optional[dict] = None, threads: int = 1):
    """``(pos, neg)``: :func:`self_matching_pos` and the offset -t volume ``neg[t, y, x]`` = cost of
    (y, x) vs (y, x + t) (+inf outside the image), float32 (T+1, H, W) each, built as ``pos``
    re-indexed (bitwise the right-view raw + box volume, tested)."""
    pos = self_matching_pos(img, max_offset, params, threads)
    neg = np.empty_like(pos)
    _k.left_to_right_volume(pos, neg, 0, pos.shape[0])
    return pos, neg


class ADCensusSource(InputSource):
    """The ``adcensus`` / ``adcensus-sgm`` input: disparity cached on disk, volumes on request.

    ``provide(frame, cache_dir, needs)``: ``needs`` is the set of need names of
    the methods to run (None = unknown: everything, volumes included). The
    volumes are computed only when ``cost_volume`` / ``right_cost_volume`` is
    among them; otherwise the cached disparity is used when its key matches.
    """

    def __init__(self, kind: str, name: Optional[str] = None, with_right: bool = True, **params):
        defaults(kind)
        self.kind = kind
        self.name = name or kind
        self.with_right = bool(with_right)
        resolve_params(kind, 1024, None, params)  # validate now, not at the first frame
        self.params = dict(params)

    def cache_key(self, frame: Frame) -> dict:
        """Everything the disparity depends on (compared verbatim with the cached key)."""
        from ..identity import file_identity

        p = {k: v for k, v in self.params.items() if k != "threads"}  # threads do not change the result
        return {"kind": self.kind, "params": dict(sorted(p.items())), "ndisp": frame.ndisp,
                "with_right": self.with_right, "version": 1,
                "left": file_identity(frame.left_path), "right": file_identity(frame.right_path)}

    def compute(self, frame: Frame, left_volume: bool = True, right_volume: bool = True) -> InputMaps:
        return compute_adcensus(frame.load_left(), frame.load_right(), kind=self.kind, ndisp=frame.ndisp,
                                params=self.params, with_right=self.with_right,
                                left_volume=left_volume, right_volume=right_volume)

    def provide(self, frame: Frame, cache_dir: Optional[Path] = None, needs=None) -> InputMaps:
        want = set(VOLUME_NEEDS) if needs is None else set(needs) & set(VOLUME_NEEDS)
        lv, rv = "cost_volume" in want, "right_cost_volume" in want
        if cache_dir is None:
            return self.compute(frame, lv, rv)
        from .cache import load_cached, store_cached

        key = self.cache_key(frame)
        if not want:
            maps = load_cached(cache_dir, self.name, frame, key, with_right=self.with_right, with_stack=False)
            if maps is not None:
                return maps
        maps = self.compute(frame, lv, rv)
        vols = (maps.cost_volume, maps.right_cost_volume)
        maps.cost_volume = maps.right_cost_volume = None  # the cache stores disparities only
        store_cached(cache_dir, self.name, frame, key, maps)
        maps.cost_volume, maps.right_cost_volume = vols
        return maps

    def describe(self) -> dict:
        return {"name": self.name, "type": self.kind, "params": dict(self.params),
                "resolved_defaults": {k: v for k, v in defaults(self.kind).items() if k not in self.params},
                "with_right": self.with_right, "provides": ["disparity"] + (["right_disparity"] if self.with_right else [])
                + list(VOLUME_NEEDS),
                "num_disparities_rule": f"frame ndisp (rounded up), else {DEFAULT_DISPARITIES}; capped at width-1",
                "cost_volume_note": "volumes recomputed per frame when a method needs them (not cached)"}


def _factory(kind):
    def make(name=None, **params):
        return ADCensusSource(kind, name, **params)
    make.__doc__ = f"Build the '{kind}' input source (see ADCensusSource)."
    return make


INPUTS.register("adcensus", _factory("adcensus"),
                description="AD-Census (census 9x7 + AD, 5x5 box) WTA, exposes its cost volumes")
INPUTS.register("adcensus-sgm", _factory("adcensus-sgm"),
                description="AD-Census + SGM (8 paths) WTA, exposes its cost volumes")
