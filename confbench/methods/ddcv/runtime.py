"""Runs the compiled DDCV backends: the explicit-SIMD pipeline on a thread pool, and the
portable auto-vectorised numba pipeline (``numba-auto``).

Explicit-SIMD pipeline (paper variant, uniform weights, windows inside the kernels' reach),
four passes, each in row blocks (``4 × threads`` of them) on one pool of
``numba.get_num_threads()`` workers: the IR kernels through ctypes (which releases the GIL),
the numba ones compiled ``nogil``; idle workers block instead of spinning. The passes run in
two pool dispatches (prep + gamma, votes + merge; ``run_blocks(after=...)``: a job waits only
for the jobs whose output it reads), and their intermediates are per-thread :func:`scratch`
arrays reused across calls.

1. prep: NaN-coded float32 copies of D and R padded with NaN (:data:`irgen.PAD` columns
   left and right, ``reach`` rows below; ``kernels_numba.prep_paper_padded_rows``);
2. gamma: per-row float64 sums of the float32 per-pixel sums (``irgen.ir_gamma``);
3. votes: each forward pair once per tile into per-block uint16 buffers (``irgen.ir_votes``);
4. merge: buffers summed, valid neighbours ``m`` counted, ``C = votes / m``
   (``kernels_numba.merge_votes_rows``).

The result is bitwise the NumPy reference's (:mod:`.reference`): integer counts, float sums
in the reference's per-pixel order, the same float32 thresholds.
"""
from __future__ import annotations

import heapq
import threading
import time
from dataclasses import dataclass

import numpy as np

from . import irgen, irgen_ref, jit
from . import kernels_numba as K
from .irgen import PAD, VOTE_REACH, Isa
from .params import PaperSpec, gamma_from_sums, kernel_ready, tap_weights, window_offsets

_POOL = {}
_SCRATCH = threading.local()


def threads() -> int:
    """Worker threads of every compiled pass: ``numba.get_num_threads()``."""
    import numba

    return numba.get_num_threads()


def nblocks(H: int, nthreads: int) -> int:
    """Row blocks per pass: 4 per thread (load balance), at most one per row."""
    return max(1, min(H, 4 * nthreads))


def _pool(n):
    from concurrent.futures import ThreadPoolExecutor

    p = _POOL.get(n)
    if p is None:
        p = _POOL[n] = ThreadPoolExecutor(max_workers=n, thread_name_prefix="ddcv-simd")
    return p


def run_blocks(jobs, nthreads, after=None):
    """Run the callables ``jobs`` on ``nthreads`` threads: this one and ``nthreads - 1`` pool
    workers take the first ready job (in list order) until none is left (dynamic balance; the
    calling thread works instead of waiting). ``after[i]``: indices (all < i) of jobs that must
    finish before job ``i`` starts, so that dependent passes share one pool dispatch (a short
    job runs as soon as its inputs are done, on whichever thread is free, instead of waiting for
    a barrier at the end of the previous pass); a worker with no ready job blocks until one
    finishes. Without ``after`` every job is ready. The first exception a job raises is
    re-raised here after the other threads stop taking jobs."""
    n = len(jobs)
    if nthreads <= 1 or n <= 1:
        for j in jobs:  # list order respects ``after``
            j()
        return
    after = [()] * n if after is None else [sorted(set(a)) for a in after]
    left = [len(a) for a in after]
    users = [[] for _ in range(n)]
    for i, a in enumerate(after):
        for d in a:
            if not 0 <= d < i:
                raise ValueError(f"run_blocks: job {i} after job {d} (must be an earlier job)")
            users[d].append(i)
    ready = [i for i in range(n) if left[i] == 0]  # a heap: the first ready job in list order
    cond = threading.Condition()
    state = {"taken": 0, "error": None}

    def work():
        while True:
            with cond:
                while not ready and state["taken"] < n and state["error"] is None:
                    cond.wait()
                if not ready or state["error"] is not None:
                    return
                i = heapq.heappop(ready)
                state["taken"] += 1
            try:
                jobs[i]()
            except BaseException as e:
                with cond:
                    state["error"] = state["error"] or e
                    cond.notify_all()
                return
            with cond:
                for u in users[i]:
                    left[u] -= 1
                    if left[u] == 0:
                        heapq.heappush(ready, u)
                cond.notify_all()

    futures = [_pool(nthreads - 1).submit(work) for _ in range(min(nthreads, n) - 1)]
    work()
    for f in futures:
        f.result()
    if state["error"] is not None:
        raise state["error"]


class Laps:
    """Stage stopwatch: ``laps("name")`` adds the wall seconds since the previous lap (or since
    construction) to ``times["name"]``; does nothing when ``times`` is None (profiling hook of
    the reference variant's pipeline, read by ``benchmarks/ddcv_speed.py``)."""

    def __init__(self, times=None):
        self.times = times
        self.t = time.perf_counter()

    def __call__(self, name):
        if self.times is not None:
            now = time.perf_counter()
            self.times[name] = self.times.get(name, 0.0) + now - self.t
            self.t = now


def scratch(name, shape, dtype):
    """An uninitialised array for the intermediate ``name`` of a pipeline, reused across calls
    made from this thread (reallocated when the shape or dtype changes): fresh multi-megabyte
    arrays each call cost their page faults (about 14 ms/MP for ddcv-ref's ~26 MB on a 2 GHz
    Xeon). Never returned to a caller; each thread that runs a pipeline keeps its own set."""
    d = getattr(_SCRATCH, "arrays", None)
    if d is None:
        d = _SCRATCH.arrays = {}
    a = d.get(name)
    if a is None or a.shape != tuple(shape) or a.dtype != np.dtype(dtype):
        a = d[name] = np.empty(shape, dtype)
    return a


def _ranges(n, nb):
    step = -(-n // nb)
    return [(r0, min(n, r0 + step)) for r0 in range(0, n, step)], step


def simd_ok(spec: PaperSpec) -> bool:
    """The explicit-SIMD kernels handle uniform weights, vote windows reaching at most
    VOTE_REACH pixels and gamma windows reaching at most PAD pixels."""
    return spec.weights == "uniform" and spec.reach <= VOTE_REACH and spec.gamma_reach <= PAD


def _prep_jobs(D, R, negate, pad_rows, isa: Isa, nb):
    """(Dp, Rp, ranges, jobs) of the prep pass: this thread's :func:`scratch` arrays and one job
    per row range of the H + pad_rows padded rows (``prep_paper_padded_rows``)."""
    H, W = D.shape
    _, Wp = irgen.layout(W, isa)
    n = H + pad_rows
    Dp = scratch("paper-Dp", (n, Wp), np.float32)
    Rp = scratch("paper-Rp", (n, Wp), np.float32)
    rng, _ = _ranges(n, nb)
    return Dp, Rp, rng, [lambda a=a, b=b: K.prep_paper_padded_rows(D, R, negate, Dp, Rp, a, b, PAD)
                         for a, b in rng]


def simd_prep(D, R, negate, pad_rows, isa: Isa, nthreads, nb):
    """NaN-padded float32 copies (Dp, Rp), shape (H + pad_rows, Wp) for ``isa``'s tiles, in
    this thread's :func:`scratch` arrays (valid until its next call; every element written)."""
    Dp, Rp, _, jobs = _prep_jobs(D, R, negate, pad_rows, isa, nb)
    run_blocks(jobs, nthreads)
    return Dp, Rp


def _gamma_jobs(Dp, Rp, H, offsets, isa: Isa, nb):
    """(rowsR, rowsD, ranges, jobs) of the gamma pass: one ``ir_gamma`` job per row range of the
    H image rows; a job reads padded rows [r0, r1 + max di) of ``Dp``/``Rp``."""
    fn = jit.kernel("gamma", offsets, isa).fn
    Wp = Dp.shape[1]
    nt = (Wp - 2 * PAD) // isa.lanes
    rowsR = np.zeros(H, np.float64)
    rowsD = np.zeros(H, np.float64)
    pR, pD, po, qo = Rp.ctypes.data, Dp.ctypes.data, rowsR.ctypes.data, rowsD.ctypes.data
    rng, _ = _ranges(H, nb)
    return rowsR, rowsD, rng, [lambda a=a, b=b: fn(pR, pD, Wp, a, b, nt, po, qo) for a, b in rng]


def simd_gamma(Dp, Rp, H, offsets, isa: Isa, nthreads, nb):
    """Per-row float64 gamma sums (rowsR, rowsD) of the NaN-padded maps (``ir_gamma``)."""
    rowsR, rowsD, _, jobs = _gamma_jobs(Dp, Rp, H, offsets, isa, nb)
    run_blocks(jobs, nthreads)
    return rowsR, rowsD


def simd_prep_gamma(D, R, negate, pad_rows, offsets, isa: Isa, nthreads, nb):
    """(Dp, Rp, rowsR, rowsD): :func:`simd_prep` and :func:`simd_gamma` in one pool dispatch,
    each gamma block queued right after the last prep block it reads (padded rows
    [r0, r1 + pad_rows), ``pad_rows`` >= the gamma window's max di) and run once those are done
    (``run_blocks(after=...)``): no barrier between the passes, the short prep jobs spread over
    the threads, and a block's padded rows are still in cache when its gamma runs."""
    H = D.shape[0]
    assert max((a for a, _ in offsets), default=0) <= pad_rows
    Dp, Rp, prng, pjobs = _prep_jobs(D, R, negate, pad_rows, isa, nb)
    rowsR, rowsD, grng, gjobs = _gamma_jobs(Dp, Rp, H, offsets, isa, nb)
    jobs, after, pos = [], [], []
    g = 0
    for j, (a, b) in enumerate(prng):
        pos.append(len(jobs))
        jobs.append(pjobs[j])
        after.append(())
        while g < len(grng) and (grng[g][1] + pad_rows <= b or j == len(prng) - 1):
            r0, r1 = grng[g]
            jobs.append(gjobs[g])
            after.append(tuple(pos[i] for i, (pa, pb) in enumerate(prng[:j + 1])
                               if pa < r1 + pad_rows and pb > r0))
            g += 1
    run_blocks(jobs, nthreads, after)
    return Dp, Rp, rowsR, rowsD


def vote_buffers(H, Wp, maxdi, nb):
    """(buf, rng, rows_per): the per-block uint16 vote buffers (blocks, rows_per + maxdi, Wp),
    a :func:`scratch` array NOT zeroed here (each block's job zeroes its own buffer right before
    its vote kernel, so the zeroing runs in parallel and leaves the buffer in that core's cache),
    and the blocks' row ranges of the H image rows."""
    rng, rows_per = _ranges(H, nb)
    return scratch("paper-buf", (len(rng), rows_per + maxdi, Wp), np.uint16), rng, rows_per


def _votes_then_merge(vote_jobs, rng, rows_per, BR, merge_jobs, nthreads):
    """Run the vote jobs of the blocks ``rng`` and ``merge_jobs`` ({block k: job merging rows
    from block k's first row on}) in one pool dispatch (``run_blocks(after=...)``): the merge
    of block k is queued right after block k's votes and runs once every block whose buffer
    (``BR`` rows from the block's first row) reaches block k's first row has its votes."""
    jobs, after, pos = [], [], []
    for k, vj in enumerate(vote_jobs):
        pos.append(len(jobs))
        jobs.append(vj)
        after.append(())
        if k in merge_jobs:
            jobs.append(merge_jobs[k])
            after.append(tuple(pos[bb] for bb in range(k + 1) if bb * rows_per + BR > rng[k][0]))
    run_blocks(jobs, nthreads, after)


def simd_votes(Dp, Rp, H, offsets, th, printed, isa: Isa, nthreads, nb, merge=None):
    """Vote buffers (blocks, rows_per + max di, Wp) uint16 (this thread's :func:`scratch`,
    valid until its next call) and rows_per (``ir_votes``). ``merge``: optionally
    (W, radius, dilation, count_centre); then C (float32 (H, W), ``merge_votes_rows``, each
    block's rows as soon as the buffers they read are complete, in the same pool dispatch)
    is returned instead."""
    fn = jit.kernel("votes", offsets, isa, printed).fn
    Wp = Dp.shape[1]
    nt = (Wp - 2 * PAD) // isa.lanes
    maxdi = max(a for a, _ in offsets)
    buf, rng, rows_per = vote_buffers(H, Wp, maxdi, nb)
    pR, pD = Rp.ctypes.data, Dp.ctypes.data
    g_lo, g_hi, mild, jump = (float(x) for x in th)

    def job(k, a, b):
        buf[k].fill(0)
        fn(pR, pD, Wp, a, b, nt, buf[k].ctypes.data, Wp, g_lo, g_hi, mild, jump)

    vote_jobs = [lambda k=k, a=a, b=b: job(k, a, b) for k, (a, b) in enumerate(rng)]
    if merge is None:
        run_blocks(vote_jobs, nthreads)
        return buf, rows_per
    W, radius, dilation, count_centre = merge
    out = np.empty((H, W), np.float32)  # returned: never a scratch array
    merge_jobs = {k: (lambda a=a, b=b: K.merge_votes_rows(buf, rows_per, PAD, Dp, H, W, radius, dilation,
                                                          count_centre, out, a, b))
                  for k, (a, b) in enumerate(rng)}
    _votes_then_merge(vote_jobs, rng, rows_per, buf.shape[1], merge_jobs, nthreads)
    return out


def simd_votes_fused(Dp, Rp, H, W, spec: PaperSpec, th, isa: Isa, nthreads, nb):
    """C (float32 (H, W)) from the fused vote kernel (dilation 1: each row finalised in the
    kernel as soon as its votes are complete); the first ``reach`` rows of each block after
    the first, which also get votes from the previous block, by ``merge_votes_rows`` in the
    same pool dispatch, as soon as the blocks they read have their votes."""
    offsets = spec.forward_pairs()
    fn = jit.kernel("votes-fused", offsets, isa, spec.printed).fn
    Wp = Dp.shape[1]
    nt = (Wp - 2 * PAD) // isa.lanes
    maxdi = max(a for a, _ in offsets)
    buf, rng, rows_per = vote_buffers(H, Wp, maxdi, nb)
    cs = scratch("paper-cs", (len(rng), Wp), np.int32)
    out = np.empty((H, W), np.float32)  # returned: never a scratch array
    pR, pD, po = Rp.ctypes.data, Dp.ctypes.data, out.ctypes.data
    g_lo, g_hi, mild, jump = (float(x) for x in th)
    cc = 1.0 if spec.count_centre else 0.0

    def job(k, a, b):
        buf[k].fill(0)
        K.col_counts(Dp, a - 1, spec.radius, cs[k])
        fn(pR, pD, Wp, a, b, nt, buf[k].ctypes.data, Wp, g_lo, g_hi, mild, jump, cs[k].ctypes.data,
           po, W, maxdi if k else 0, cc, H)

    vote_jobs = [lambda k=k, a=a, b=b: job(k, a, b) for k, (a, b) in enumerate(rng)]
    merge_jobs = {k: (lambda a=a, b=b: K.merge_votes_rows(buf, rows_per, PAD, Dp, H, W, spec.radius, 1,
                                                          spec.count_centre, out, a, min(b, a + maxdi)))
                  for k, (a, b) in enumerate(rng) if k}
    _votes_then_merge(vote_jobs, rng, rows_per, buf.shape[1], merge_jobs, nthreads)
    return out


def paper_simd(D, R, spec: PaperSpec, isa: Isa, nthreads=None):
    """Paper variant on the explicit-SIMD kernels for ``isa``: (conf, gamma). ``D``/``R``
    C-contiguous float32 (``kernel_ready``); ``simd_ok(spec)`` must hold. Two pool dispatches:
    prep + gamma (:func:`simd_prep_gamma`), then votes + C; the barrier between them is the
    global gamma the vote thresholds need."""
    jit.require(isa, "simd-" + isa.name)
    nthreads = threads() if nthreads is None else nthreads
    H, W = D.shape
    nb = nblocks(H, nthreads)
    reach = max(spec.reach, int(spec.godi.max(initial=0)))
    gamma = spec.gamma
    if gamma is None:
        Dp, Rp, rowsR, rowsD = simd_prep_gamma(D, R, spec.negate, reach, spec.forward_pairs(gamma_window=True),
                                               isa, nthreads, nb)
        gamma = gamma_from_sums(float(np.sum(rowsR)), float(np.sum(rowsD)))
    else:
        Dp, Rp = simd_prep(D, R, spec.negate, reach, isa, nthreads, nb)
    th = spec.thresholds(gamma)
    if spec.dilation == 1:
        return simd_votes_fused(Dp, Rp, H, W, spec, th, isa, nthreads, nb), gamma
    out = simd_votes(Dp, Rp, H, spec.forward_pairs(), th, spec.printed, isa, nthreads, nb,
                     merge=(W, spec.radius, spec.dilation, spec.count_centre))
    return out, gamma


def paper_auto(D, R, spec: PaperSpec, nthreads=None):
    """Paper variant on the portable auto-vectorised numba kernels (any window, Gaussian
    weights too): prep, gamma sums + column counts, votes or weighted gather. (conf, gamma)."""
    D, R = K.prep_paper(kernel_ready(D), kernel_ready(R), bool(spec.negate))
    H = D.shape[0]
    rowsR, rowsD, col = K.gamma_rows_pairs(D, R, spec.godi, spec.godj, spec.radius, spec.dilation,
                                           spec.gamma is None)
    gamma = spec.gamma
    if gamma is None:
        gamma = gamma_from_sums(float(np.sum(rowsR)), float(np.sum(rowsD)))
    g_lo, g_hi, mild, jump = spec.thresholds(gamma)
    if spec.weights == "uniform":
        nb = nblocks(H, threads() if nthreads is None else nthreads)
        out = K.paper_conf_sym(D, R, col, spec.odi, spec.odj, spec.radius, spec.dilation, g_lo,
                               g_hi, mild, jump, spec.printed, spec.count_centre, nb)
        return out, gamma
    tdi, tdj = window_offsets(spec.radius, spec.dilation)
    tw = tap_weights(spec.radius, spec.weights, spec.spatial_sigma)
    wc = 1.0 if spec.count_centre else 0.0
    return K.gather_weighted(D, R, tdi, tdj, tw, wc, g_lo, g_hi, mild, jump, spec.printed), gamma


def ref_layout(W, dilation, radius, isa: Isa = irgen.AVX512):
    """(seg, Wq, ntiles) of the reference kernels' column-permuted rows: each residue class of
    the columns modulo ``dilation`` in a segment of ``seg`` columns (>= its columns + radius
    NaN, a multiple of 16), PAD NaN columns on both sides, ``isa.lanes``-pixel tiles over the
    segments."""
    nq = -(-W // dilation)
    seg = -(-(nq + radius) // 16) * 16
    return seg, 2 * PAD + dilation * seg, dilation * seg // isa.lanes


def ref_simd_ok(radius) -> bool:
    """The explicit-SIMD reference kernels handle windows of at most VOTE_REACH taps each side."""
    return radius <= VOTE_REACH


@dataclass
class RefMaps:
    """The explicit-SIMD reference pipeline's prepared maps (``ref_prep_simd``): ``D``/``R``
    (H, W) float32, NaN = invalid; ``Dg``/``Rg`` the gamma kernel's edge-replicated copies (D0
    = D with 0 for invalid; image pixel (0, 0) at (1, 1)); ``Dp``/``Rp`` the column-permuted
    NaN-padded copies for the weight sums and against-votes (``ref_layout``: ``seg``, ``Wq``),
    ``maxdi`` NaN rows below the image."""
    D: np.ndarray
    R: np.ndarray
    Dg: np.ndarray
    Rg: np.ndarray
    Dp: np.ndarray
    Rp: np.ndarray
    seg: int
    Wq: int


def ref_prep_simd(D, R, negate, radius, dilation, maxdi, nthreads=None) -> RefMaps:
    """All prepared maps of the explicit-SIMD reference pipeline in one pass on the thread pool
    (``kernels_numba.ref_prep_simd_rows``), in this thread's :func:`scratch` arrays (valid
    until its next call)."""
    nthreads = threads() if nthreads is None else nthreads
    D, R = kernel_ready(D), kernel_ready(R)
    H, W = D.shape
    seg, Wq, _ = ref_layout(W, dilation, radius)
    Do, Ro = (scratch("ref-" + k, (H, W), np.float32) for k in ("D", "R"))
    Dg, Rg = (scratch("ref-" + k, (H + 2, W + 2 + PAD), np.float32) for k in ("Dg", "Rg"))
    Dp, Rp = (scratch("ref-" + k, (H + maxdi, Wq), np.float32) for k in ("Dp", "Rp"))
    rng, _ = _ranges(H, nblocks(H, nthreads))
    run_blocks([lambda a=a, b=b: K.ref_prep_simd_rows(D, R, bool(negate), Do, Ro, Dg, Rg, Dp, Rp, a, b, PAD,
                                                      dilation, seg) for a, b in rng], nthreads)
    return RefMaps(Do, Ro, Dg, Rg, Dp, Rp, seg, Wq)


def ref_gamma_simd(P: RefMaps, offsets, isa: Isa, nthreads=None):
    """Per-row sums (rowsR, rowsD, rowsNR, rowsND) of the reference gamma for a window of
    ``offsets`` within one pixel (``irgen_ref.ir_ref_gamma`` on the edge-replicated maps), the
    numbers of ``kernels_numba.gamma_rows_clamped``."""
    nthreads = threads() if nthreads is None else nthreads
    H, W = P.D.shape
    fn = jit.kernel("ref-gamma", tuple(offsets), isa).fn
    Wg = P.Dg.shape[1]
    nt = -(-W // isa.lanes)
    out = tuple(np.empty(H, np.float64) for _ in range(3))
    pR, pD = P.Rg.ctypes.data + 4 * (Wg + 1), P.Dg.ctypes.data + 4 * (Wg + 1)
    po = [o.ctypes.data for o in out]
    rng, _ = _ranges(H, nblocks(H, nthreads))
    run_blocks([lambda a=a, b=b: fn(pR, pD, Wg, a, b, nt, W, *po) for a, b in rng], nthreads)
    return (*out, np.full(H, float(len(offsets) * W)))


def ref_conf_simd(P: RefMaps, w1, odi, odj, wq, scale, th, radius, dilation, isa: Isa = irgen.AVX512,
                  nthreads=None, laps=None):
    """Reference-variant confidence (before the left-right step) on the explicit-SIMD kernels
    for ``isa`` from the prepared maps ``P`` (:func:`ref_prep_simd`): the separable weight sums
    Σw (``ir_ref_den_h`` + ``ir_ref_den_v``, the same float64 operations as
    ``kernels_numba.ref_den``), symmetric integer against-weights (``ir_ref_votes``), merge.
    Bitwise ``kernels_numba.ref_conf_sym`` of ``ref_den``. ``laps``: an optional
    :class:`Laps` (stages "den", "votes", "merge")."""
    jit.require(isa, "simd-" + isa.name)
    laps = laps or Laps()
    nthreads = threads() if nthreads is None else nthreads
    D, R, Dp, Rp, seg, Wq = P.D, P.R, P.Dp, P.Rp, P.seg, P.Wq
    H, W = D.shape
    nt = ref_layout(W, dilation, radius, isa)[2]
    maxdi = int(odi.max(initial=0))
    assert Dp.shape[0] >= H + maxdi
    nb = nblocks(H, nthreads)
    rng, rows_per = _ranges(H, nb)
    vpad = radius * dilation  # zero rows above and below hs: rows outside the image add +0
    hs = scratch("ref-hs", (H + 2 * vpad, Wq), np.float64)
    hs[:vpad] = 0.0
    hs[H + vpad:] = 0.0
    den = scratch("ref-den", (H, Wq), np.float64)
    w1t = tuple(float(x) for x in w1)
    fh = jit.kernel("ref-den-h", w1t, isa).fn
    fv = jit.kernel("ref-den-v", (dilation, w1t), isa).fn
    ph = hs.ctypes.data + vpad * Wq * 8
    run_blocks([lambda a=a, b=b: fh(Rp.ctypes.data, Dp.ctypes.data, Wq, a, b, nt, ph, Wq)
                for a, b in rng], nthreads)
    run_blocks([lambda a=a, b=b: fv(ph, Wq, a, b, nt, den.ctypes.data, Wq) for a, b in rng], nthreads)
    laps("den")
    pairs = tuple((int(a), int(b) // dilation, int(w)) for a, b, w in zip(odi, odj, wq))
    fns = [jit.kernel("ref-votes", g, isa).fn for g in irgen_ref.ref_vote_groups(pairs, isa)]
    buf = scratch("ref-buf", (len(rng), rows_per + maxdi, Wq), np.int32)
    buf.fill(0)
    pR, pD = Rp.ctypes.data, Dp.ctypes.data
    t = [float(x) for x in th]

    def votes(k, a, b):
        for fn in fns:
            fn(pR, pD, Wq, a, b, nt, buf[k].ctypes.data, Wq, *t)

    run_blocks([lambda k=k, a=a, b=b: votes(k, a, b) for k, (a, b) in enumerate(rng)], nthreads)
    laps("votes")
    out = np.empty((H, W), np.float32)
    run_blocks([lambda a=a, b=b: K.ref_merge_rows(buf, rows_per, PAD, dilation, seg, D, R, den, scale,
                                                  out, a, b) for a, b in rng], nthreads)
    laps("merge")
    return out


def lr_warp_diff(DL, DR, nthreads=None):
    """``kernels_numba.lr_warp_diff`` (fused warp + difference, the same bits) on the pool."""
    nthreads = threads() if nthreads is None else nthreads
    H, W = DL.shape
    diff = scratch("lr-diff", (H, W), np.float32)
    valid = scratch("lr-valid", (H, W), np.bool_)
    rng, _ = _ranges(H, nblocks(H, nthreads))
    run_blocks([lambda a=a, b=b: K.lr_warp_diff_rows(DL, DR, DL, diff, valid, a, b) for a, b in rng],
               nthreads)
    return diff, valid
