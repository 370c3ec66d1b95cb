"""Speed and memory of the AD-Census matcher and of every cost-volume measure.

    nice -n 19 python benchmarks/cost_measures_speed.py [--repeats 3] [--threads 2] [--disparities 192]

Frame: KITTI 2015 000046_10 (375 x 1242) from the shared data folder when it is
there ($CONFBENCH_SHARED/data or ../shared/data), else a synthetic pair of the
same size (random texture shifted by 20 px; says so). Search range 192.

Prints, per stage, the median wall time of ``--repeats`` calls after one warm-up
(confbench.timing.time_call), CPU time, ms per megapixel and the ratio to a
baseline timed in the same process:

* matcher stages vs OpenCV SGBM (the ``sgbm`` input's defaults, 3-way mode, 192
  disparities) on the same pair;
* measures vs one numpy pass over the volume (``cv.min(axis=0)``, the memory
  floor of any measure that reads the whole volume once);
* the volume statistics of every measure alone: the per-measure reference kernels
  (``cost_measures_kernels``: curve_stats [+ local], neighbours, exp_sums, right_min_at_match, the
  path before the fused pass) vs the fused pass (``cost_fused.statistics``) on the same request;
* all the cost-volume measures of one frame: the sum of their reference-kernel times vs the
  runner's way (``cost_fused.run_batch`` once, then every method reading the batch), whole methods.

The header prints the CPU model, the vector ISA from /proc/cpuinfo (avx512f / avx2) and the
number of threads of the fused pass (numba's, capped by ``--threads``).

Peak RSS: each matcher configuration also runs once in a fresh child process
and reports that process's peak resident memory (ru_maxrss), so the figure is
the matcher's own, not this process's history.
Targets (issue #24): AD-Census + 8-path SGM <= 1.5 s per KITTI frame, each measure <= 100 ms/MP,
all 24 together <= 400 ms/MP, printed MET / NOT met at the end with the read floor (every value of
the volume read once on the same threads, ``read_floor``) beside them. /proc/loadavg is printed:
compare ratios across runs.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
H, W = 375, 1242


def load_pair():
    shared = Path(os.environ.get("CONFBENCH_SHARED", ROOT.parent / "shared")) / "data" / "kitti2015" / "training"
    lp, rp = shared / "image_2" / "000046_10.png", shared / "image_3" / "000046_10.png"
    if lp.exists() and rp.exists():
        from confbench.io.images import read_image
        return read_image(lp), read_image(rp), "KITTI 2015 000046_10 (real)"
    rng = np.random.default_rng(0)
    base = rng.integers(0, 256, (H, W + 20, 3)).astype(np.uint8)
    import cv2
    base = cv2.GaussianBlur(base, (3, 3), 0)
    return np.ascontiguousarray(base[:, 20:]), np.ascontiguousarray(base[:, :W]), "SYNTHETIC texture pair (no shared data)"


def child(kind, threads, D, with_right):
    """Run the matcher once in this (fresh) process; print peak RSS and time as JSON."""
    import time

    from confbench.inputs.adcensus import compute_adcensus
    L, R, _ = load_pair()
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t = time.perf_counter()
    m = compute_adcensus(L, R, kind, params=dict(threads=threads, num_disparities=D),
                         with_right=with_right, right_volume=with_right)
    dt = time.perf_counter() - t
    assert m.cost_volume is not None
    print(json.dumps({"peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "rss_before_mb": base / 1024, "first_call_s": dt}))


def isa() -> str:
    try:
        flags = next(line for line in open("/proc/cpuinfo") if line.startswith("flags")).split()
    except (OSError, StopIteration):
        return "unknown"
    return ", ".join(f for f in ("avx512f", "avx512bw", "avx512vl", "avx2", "fma", "neon", "asimd") if f in flags) or "none"


def old_stats(cv, rcv, req):
    """The statistics of request ``req`` by the per-measure reference kernels (one call each)."""
    from confbench.methods import cost_measures_kernels as K
    D, H, W = cv.shape
    f = lambda: np.empty((H, W), np.float32)  # noqa: E731
    i = lambda: np.empty((H, W), np.int32)  # noqa: E731
    r = dict(c1=f(), d1=i(), c2=f(), d2=i(), c2m=f(), d2m=i(), csum=f(), cmax=f(), nfinite=i(), nlocal=i())
    K.curve_stats(cv, 0, H, bool(req["local"]), *r.values())
    if req["nb"]:
        K.neighbours(cv, r["d1"], 0, H, f(), f())
    for m, sc in req["exps"]:
        K.exp_sums(cv, r["c1"], r["d1"], m, sc, 0, H, np.empty((H, W)))
    if req["rmin"]:
        K.right_min_at_match(rcv, r["d1"], f())
    return r


def read_floor(cv, threads, rep):
    """Median wall seconds of the cheapest pass that reads every value of ``cv`` once: the minimum
    over d per pixel (a numba ``nogil`` kernel over row bands) on ``threads`` threads, the way the
    fused pass splits the work. Any measure that reads the whole float32 volume once costs at least
    this on this host (its memory bandwidth): the floor the per-measure targets are held against."""
    from concurrent.futures import ThreadPoolExecutor

    import numba as nb

    from confbench.timing import time_call

    @nb.njit(nogil=True, cache=False)
    def min_rows(v, y0, y1, out):
        D = v.shape[0]
        for y in range(y0, y1):
            o = out[y]
            o[:] = v[0, y]
            for d in range(1, D):
                r = v[d, y]
                for x in range(o.size):
                    if r[x] < o[x]:
                        o[x] = r[x]

    H = cv.shape[1]
    out = np.empty(cv.shape[1:], np.float32)
    bands = [(a, min(H, a + -(-H // (4 * threads)))) for a in range(0, H, -(-H // (4 * threads)))]
    with ThreadPoolExecutor(max_workers=threads) as pool:
        def run():
            for f in [pool.submit(min_rows, cv, a, b, out) for a, b in bands]:
                f.result()
        _, st = time_call(run, warmup=1, repeats=max(rep, 3))
    return st["median_s"]


def first_touch(nbytes: int, rep: int) -> float:
    """Median wall seconds to allocate ``nbytes`` of fresh memory with NumPy (its default
    huge-page advice) and write every page once, on one thread: what a call that returns fresh
    volumes pays on top of its arithmetic (page faults and the kernel's zeroing)."""
    from confbench.timing import time_call

    def touch():
        a = np.empty(nbytes // 4, np.float32)
        a[...] = 0.0

    _, st = time_call(touch, warmup=1, repeats=max(rep, 3))
    return st["median_s"]


def matcher_stages(L, R, D, thr, rep):
    """adcensus-sgm (8 paths, left volume) stage by stage, each stage's old kernel vs the current one
    on the same data (old = the kernel before issue #24, kept as the tests' reference)."""
    import cv2
    from concurrent.futures import ThreadPoolExecutor

    from confbench.inputs import adcensus as A
    from confbench.inputs import adcensus_kernels as K
    from confbench.timing import ms_per_megapixel, time_call
    p = A.resolve_params("adcensus-sgm", L.shape[1], None, dict(threads=thr, num_disparities=D))
    luts = A._luts(p)
    pool = ThreadPoolExecutor(max_workers=thr) if thr > 1 else None
    gl, gr = cv2.cvtColor(L, cv2.COLOR_RGB2GRAY), cv2.cvtColor(R, cv2.COLOR_RGB2GRAY)
    P1, P2, sc = np.float32(p["p1"]), np.float32(p["p2"]), np.float32(1.0 / 8)
    cl, cr = K.census(gl, 4, 3), K.census(gr, 4, 3)
    raw = A._box(A._raw(L, R, cl, cr, luts, D, False, pool, thr), 2, False, pool, thr)
    S = np.zeros_like(raw)
    stages = [
        ("census (2 images)", lambda: (K.census(gl, 4, 3), K.census(gr, 4, 3)),
         lambda: (A._census(gl, 4, 3, pool, thr), A._census(gr, 4, 3, pool, thr))),
        ("raw AD-Census costs", lambda: A._parallel(pool, lambda a, b: K.raw_costs(L, R, cl, cr, luts[0], luts[1], S,
                                                                                  a, b, False), L.shape[0], thr * 4),
         lambda: A._raw(L, R, cl, cr, luts, D, False, pool, thr, out=S)),
        ("5x5 box mean", lambda: A._box(S, 2, False, pool, thr), None),
        ("SGM horizontal paths", lambda: A._parallel(pool, lambda a, b: K.sgm_horizontal(raw, S, P1, P2, sc, a, b),
                                                      raw.shape[1], thr),
         lambda: A._parallel(pool, lambda a, b: A._horizontal(raw, S, P1, P2, sc, a, b), raw.shape[1], thr)),
        ("SGM vertical+diagonal, 2 sweeps", lambda: [K.sgm_vertical(raw, S, P1, P2, dy, True, sc) for dy in (1, -1)],
         lambda: [A._vertical(raw, S, P1, P2, dy, True, sc, pool, thr) for dy in (1, -1)]),
        ("WTA + subpixel", lambda: A._wta(raw, True, pool, thr), None),
    ]
    print(f"\nadcensus-sgm stages (8 paths, left volume, {thr} thread(s)): old kernel vs current")
    print(f"{'stage':34s} {'old s':>7s} {'new s':>7s} {'x faster':>8s}")
    tot_old = tot_new = 0.0
    for name, old, new in stages:
        _, a = time_call(old, warmup=1, repeats=rep)
        b = a if new is None else time_call(new, warmup=1, repeats=rep)[1]
        tot_old += a["median_s"]
        tot_new += b["median_s"]
        print(f"{name:34s} {a['median_s']:7.3f} {b['median_s']:7.3f} {a['median_s'] / b['median_s']:8.2f}"
              + ("" if new is not None else "  (one kernel timed: no former version kept)"))
    print(f"{'sum of stages':34s} {tot_old:7.3f} {tot_new:7.3f} {tot_old / tot_new:8.2f}  "
          f"({ms_per_megapixel(tot_new, L.shape):.0f} ms/MP now; target 1.5 s per frame)")
    if pool is not None:
        pool.shutdown()
    return tot_new


def fused_section(inp, names, shape, rep, floor_ms):
    """Per measure: reference kernels vs the fused pass; then all together. Returns
    ({measure: (whole-method ms/MP, volume reads)}, all-24 batched ms/MP); ``floor_ms`` = one read
    of the volume (:func:`read_floor`), printed beside each measure times the volumes it reads."""
    from confbench.methods import cost_fused as F
    from confbench.methods import cost_measures as cm
    from confbench.methods import get_method
    from confbench.timing import ms_per_megapixel, time_call
    cv, rcv = inp.cost_volume, inp.right_cost_volume
    mp = lambda st: ms_per_megapixel(st["median_s"], shape)  # noqa: E731
    print(f"\nvolume statistics per measure, reference kernels vs fused pass ({F.threads()} thread(s) for the "
          "fused pass, 1 for the reference kernels); method = the whole registered method (fused path)")
    print(f"{'measure':10s} {'old ms/MP':>10s} {'fused ms/MP':>11s} {'x faster':>8s} {'method ms/MP':>12s} "
          f"{'reads':>5s} {'floor':>6s}  target 100")
    old_sum, meths, per = 0.0, [], {}
    for n in names:
        m = get_method(n)
        req = F.request_of(n, m.params)
        meths.append(m)
        if req is None:
            continue
        _, a = time_call(lambda: old_stats(cv, rcv, req), warmup=0, repeats=1)
        _, b = time_call(lambda: F.statistics(cv, req, rcv), warmup=1, repeats=rep)
        cm._SELF_CACHE.clear()
        _, c = time_call(lambda: m(inp), warmup=0, repeats=1)
        old_sum += mp(a)
        reads = 1 + bool(req["rmin"])  # lrd also reads the right volume (its best cost per right pixel)
        per[n] = (mp(c), reads)
        print(f"{n:10s} {mp(a):10.0f} {mp(b):11.0f} {mp(a) / mp(b):8.1f} {mp(c):12.0f} {reads:5d} "
              f"{reads * floor_ms:6.0f}  {'ok' if mp(c) <= 100 else 'over'}")

    def together():
        cm._SELF_CACHE.clear()
        F.run_batch(inp, [m for m in meths if m.record.batch is not None])
        try:
            return [m(inp) for m in meths]
        finally:
            F.release(inp)
    _, t = time_call(together, warmup=0, repeats=1)
    _, tb = time_call(lambda: F.statistics(cv, F.union([F.request_of(m.name, m.params) for m in meths
                                                        if F.request_of(m.name, m.params)]), rcv), warmup=0, repeats=1)
    print(f"all {len(meths)} measures: reference kernels' statistics summed {old_sum:.0f} ms/MP; fused pass for all "
          f"{mp(tb):.0f} ms/MP ({old_sum / mp(tb):.1f}x); all {len(meths)} whole methods batched (the runner's "
          f"way) {mp(t):.0f} ms/MP  target 400: {'ok' if mp(t) <= 400 else 'over'}")
    return per, mp(t), len(meths)


def targets(matcher_s, per, all_ms, n_all, floor_ms, D, threads):
    """The issue's three targets, MET / NOT met, each with the read floor beside it; ``matcher_s``:
    (whole adcensus-sgm 8-path left-volume call, sum of its stages, (MB of fresh volumes the call
    writes, their first-touch seconds)) in seconds, or None."""
    print(f"\ntargets (floor: one read of a float32 volume, D = {D} x 4 B per pixel, on {threads} thread(s): "
          f"{floor_ms:.0f} ms/MP = {D * 4 / floor_ms:.1f} GB/s)")
    if matcher_s is not None:
        whole, stages, (fresh_mb, touch_s) = matcher_s
        print(f"  AD-Census + 8-path SGM <= 1.5 s per KITTI frame (the whole matcher, left volume): "
              f"{whole:.2f} s: {'MET' if whole <= 1.5 else 'NOT met'} (its stages timed one by one sum to {stages:.2f} s; "
              f"the call writes {fresh_mb:.0f} MB of fresh volumes, raw costs and SGM sums: first touch of that much "
              f"fresh memory alone, one thread, {touch_s:.2f} s here)")
    if per:
        ok = [n for n, (w, _) in per.items() if w <= 100]
        below = [n for n, (_, r) in per.items() if r * floor_ms > 100]
        print(f"  each measure <= 100 ms/MP: {len(ok)} of {len(per)} met"
              + (f" ({', '.join(ok)})" if ok else "") + f"; the read floor alone is {floor_ms:.0f} ms/MP per volume read"
              + (f": {len(below)} of {len(per)} measures cannot meet it on this host ({', '.join(below)})"
                 if below else ": not forbidden by the floor"))
        print(f"  all {n_all} together <= 400 ms/MP: {all_ms:.0f}: {'MET' if all_ms <= 400 else 'NOT met'}; "
              f"floor of reading the left and right volumes once each: {2 * floor_ms:.0f} ms/MP")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--disparities", type=int, default=192)
    ap.add_argument("--measures", default="all", help="comma-separated measure names (default: all)")
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--measures-only", action="store_true", help="skip the matcher timings (the volume is computed once)")
    ap.add_argument("--child", nargs=4, metavar=("KIND", "THREADS", "D", "WITH_RIGHT"), help=argparse.SUPPRESS)
    import host

    host.allocator_arg(ap)
    a = ap.parse_args()
    if a.child:
        child(a.child[0], int(a.child[1]), int(a.child[2]), a.child[3] == "1")
        return

    from tqdm import tqdm

    from confbench.frame import Inputs
    from confbench.inputs.adcensus import compute_adcensus
    from confbench.inputs.matchers import compute_matcher
    from confbench.methods import METHODS, get_method, method_names
    from confbench.timing import cpu_model, ms_per_megapixel, time_call

    L, R, what = load_pair()
    D, thr, rep = a.disparities, a.threads, a.repeats
    mp = L.shape[0] * L.shape[1] / 1e6
    import numba
    numba.set_num_threads(min(thr, numba.config.NUMBA_NUM_THREADS))
    print(f"frame: {what}, {L.shape[1]}x{L.shape[0]} ({mp:.3f} MP), D = {D}; CPU: {cpu_model()}, ISA: {isa()}, "
          f"{os.cpu_count()} cores; threads = {thr}; load average {os.getloadavg()[0]:.1f}")
    print(host.use_allocator(a.allocator))

    _, base = time_call(lambda: compute_matcher("sgbm", L, R, params=dict(num_disparities=D),
                                                with_right=False, with_stack=False), warmup=1, repeats=rep)
    print(f"\nbaseline OpenCV SGBM (3-way, D={D}, left only): {base['median_s']:.2f} s wall, "
          f"{base['cpu_median_s']:.2f} s CPU")
    print(f"{'matcher stage':44s} {'wall s':>7s} {'cpu s':>7s} {'ms/MP':>8s} {'x SGBM':>7s} {'peak RSS MB':>11s}")
    configs = [("adcensus", {}, False), ("adcensus", {}, True),
               ("adcensus-sgm", {"paths": 4}, False), ("adcensus-sgm", {"paths": 8}, False),
               ("adcensus-sgm", {"paths": 8}, True)]
    if a.measures_only:
        configs = []
        vols = compute_adcensus(L, R, "adcensus", params=dict(threads=thr, num_disparities=D))
    for kind, extra, right in configs:
        params = dict(threads=thr, num_disparities=D, **extra)
        m, st = time_call(lambda: compute_adcensus(L, R, kind, params=params, with_right=right,
                                                   right_volume=right), warmup=1, repeats=rep)
        rss = "-"
        if not a.skip_memory and not extra.get("paths") == 4:
            out = subprocess.run([sys.executable, __file__, "--child", kind, str(thr), str(D), "1" if right else "0"],
                                 capture_output=True, text=True, check=True)
            rss = f"{json.loads(out.stdout.strip().splitlines()[-1])['peak_rss_mb']:.0f}"
        label = f"{kind}{' ' + str(extra['paths']) + ' paths' if extra else ''}, {'left+right' if right else 'left'} volume"
        print(f"{label:44s} {st['median_s']:7.2f} {st['cpu_median_s']:7.2f} "
              f"{ms_per_megapixel(st['median_s'], L.shape):8.0f} {st['median_s'] / base['median_s']:7.1f} {rss:>11s}")
        if right and kind == "adcensus":
            vols = m
        if kind == "adcensus-sgm" and extra.get("paths") == 8 and not right:
            whole_sgm = st["median_s"]
        del m
    stages_s = None if a.measures_only else matcher_stages(L, R, D, thr, rep)
    fresh = 2 * D * L.shape[0] * L.shape[1] * 4  # the 8-path call's raw + SGM volumes, float32
    touch = None if a.measures_only else (fresh / 2**20, first_touch(fresh, rep))
    inp = Inputs(disparity=vols.disparity, right_disparity=vols.right_disparity, left_image=L, right_image=R,
                 cost_volume=vols.cost_volume, right_cost_volume=vols.right_cost_volume)
    cv = vols.cost_volume
    _, floor = time_call(lambda: cv.min(axis=0), warmup=1, repeats=rep)
    fl = ms_per_megapixel(floor["median_s"], L.shape)
    fl_t = ms_per_megapixel(read_floor(cv, thr, rep), L.shape)
    print(f"\nread floor: every value of the {cv.nbytes / 2**20:.0f} MB volume read once (min over d), {thr} thread(s): "
          f"{fl_t:.0f} ms/MP")
    print(f"\nmeasures on the adcensus volume (single thread each; floor = numpy cv.min(axis=0): {fl:.0f} ms/MP)")
    print(f"{'measure':18s} {'ms/MP':>8s} {'cpu ms/MP':>9s} {'x floor':>8s}  target 100 ms/MP")
    names = [n for n in method_names() if METHODS.get(n).family == "cost-volume"]
    if a.measures != "all":
        names = [n for n in names if n in a.measures.split(",")]
    print("(the self-matching memo of dts/dsm is cleared before every call: each timing includes its "
          "self-matching volumes)")
    from confbench.methods import cost_measures as cm

    def fresh(meth):
        cm._SELF_CACHE.clear()
        return meth(inp)

    rows = []
    for n in tqdm(names, desc="measures", leave=False):
        meth = get_method(n)
        _, st = time_call(lambda: fresh(meth), warmup=1, repeats=rep)
        rows.append((n, ms_per_megapixel(st["median_s"], L.shape), ms_per_megapixel(st["cpu_median_s"], L.shape)))
    for n, w, c in rows:
        print(f"{n:18s} {w:8.0f} {c:9.0f} {w / fl:8.1f}  {'ok' if w <= 100 else 'over'}")
    per, all_ms, n_all = fused_section(inp, [n for n in names if n in cm.COST_MEASURES], L.shape, rep, fl_t)
    targets(None if a.measures_only else (whole_sgm, stages_s, touch), per, all_ms, n_all, fl_t, D, thr)
    print(f"\nprocess peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB "
          f"(both adcensus volumes of {cv.nbytes / 2**20:.0f} MB each are held while the measures run)")


if __name__ == "__main__":
    main()
