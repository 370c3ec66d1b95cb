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
  floor of any measure that reads the whole volume once).

Peak RSS: each matcher configuration also runs once in a fresh child process
and reports that process's peak resident memory (ru_maxrss), so the figure is
the matcher's own, not this process's history.
Targets (issue #15): matcher <= 2 s per KITTI frame on 2 cores, each measure <= 100 ms/MP.
The machine may be shared: compare ratios, not absolute times, across runs.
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


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--disparities", type=int, default=192)
    ap.add_argument("--measures", default="all", help="comma-separated measure names (default: all)")
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--measures-only", action="store_true", help="skip the matcher timings (the volume is computed once)")
    ap.add_argument("--child", nargs=4, metavar=("KIND", "THREADS", "D", "WITH_RIGHT"), help=argparse.SUPPRESS)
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
    print(f"frame: {what}, {L.shape[1]}x{L.shape[0]} ({mp:.3f} MP), D = {D}; CPU: {cpu_model()}, "
          f"{os.cpu_count()} cores; threads = {thr}; load average {os.getloadavg()[0]:.1f} (shared machine)")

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
        del m
    inp = Inputs(disparity=vols.disparity, right_disparity=vols.right_disparity, left_image=L, right_image=R,
                 cost_volume=vols.cost_volume, right_cost_volume=vols.right_cost_volume)
    cv = vols.cost_volume
    _, floor = time_call(lambda: cv.min(axis=0), warmup=1, repeats=rep)
    fl = ms_per_megapixel(floor["median_s"], L.shape)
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
    print(f"\nprocess peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB "
          f"(both adcensus volumes of {cv.nbytes / 2**20:.0f} MB each are held while the measures run)")


if __name__ == "__main__":
    main()
