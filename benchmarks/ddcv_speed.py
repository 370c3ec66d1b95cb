"""Speed of DDCV (both variants): ms per megapixel, speed-up over the NumPy reference.

    python benchmarks/ddcv_speed.py            # 375×1242 and 1000×1000, 15 repeats
    python benchmarks/ddcv_speed.py --quick    # fewer repeats, NumPy reference timed once

Inputs are synthetic but realistic (a smooth random prior, a disparity that follows it with
noise, outliers and 5 % invalid pixels). The first call of each kernel (JIT / cache load) is a
warm-up and is not timed. Reported: median wall time over the repeats (ms / MP), the median
process CPU time (``time.process_time``, all threads) as a load indicator, the NumPy
reference's time measured in the same run and the resulting speed-up, and numba's thread count.
"""
from __future__ import annotations

import argparse
import os

import numpy as np

from confbench.timing import time_call


def make_inputs(H, W, seed=0):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    R = (np.sin(x / 37.0) + np.cos(y / 23.0) + 0.002 * x).astype(np.float32)
    R += (rng.random((H, W)) < 0.01) * np.float32(2.0)
    D = (20.0 * R + 40.0 + rng.normal(scale=0.7, size=(H, W))).astype(np.float32)
    out = rng.random((H, W)) < 0.05
    D[out] = rng.uniform(1, 100, size=int(out.sum())).astype(np.float32)
    D[rng.random((H, W)) < 0.05] = np.nan
    return D, R


def timeit(fn, repeats):
    """(wall median, ...) of ``repeats`` timed calls, via confbench's timing harness (no warm-up here)."""
    _, st = time_call(fn, warmup=0, repeats=repeats)
    return st["median_s"], st["cpu_median_s"], st["min_s"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="3 repeats, NumPy reference once")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--sizes", default="375x1242,1000x1000")
    ap.add_argument("--profile", action="store_true", help="also time each numba stage")
    args = ap.parse_args(argv)

    import numba

    from confbench.methods.ddcv import ddcv_confidence, ddcv_ref_confidence

    reps = args.repeats or (3 if args.quick else 15)
    np_reps = 1 if args.quick else 3
    print(f"numba {numba.__version__}, threads used: {numba.get_num_threads()}, "
          f"cpus: {os.cpu_count()}, load avg: {os.getloadavg()[0]:.2f}")
    print(f"{'variant':9s} {'size':>10s} {'ms/MP':>8s} {'min ms/MP':>9s} {'cpu ms/MP':>9s} "
          f"{'numpy ms/MP':>11s} {'speed-up':>8s}")
    for size in args.sizes.split(","):
        H, W = (int(s) for s in size.lower().split("x"))
        D, R = make_inputs(H, W)
        mp = H * W / 1e6
        for name, fn in (("ddcv", ddcv_confidence), ("ddcv-ref", ddcv_ref_confidence)):
            fast = lambda: fn(D, R, backend="numba")
            ref = lambda: fn(D, R, backend="numpy")
            a = fast()  # warm-up: JIT compile or load from cache
            assert np.array_equal(a, ref()), "numba and numpy backends disagree"
            wall, cpu, best = timeit(fast, reps)
            npwall, _, _ = timeit(ref, np_reps)
            print(f"{name:9s} {size:>10s} {1e3 * wall / mp:8.2f} {1e3 * best / mp:9.2f} "
                  f"{1e3 * cpu / mp:9.2f} {1e3 * npwall / mp:11.1f} {npwall / wall:7.1f}x")
        if args.profile:
            profile(D, R, reps)
    print(f"load avg after: {os.getloadavg()[0]:.2f}")


def profile(D, R, reps):
    """Per-stage wall / CPU time of the numba pipelines (ms per MP)."""
    from confbench.methods import ddcv_kernel as K
    from confbench.methods.ddcv import (_nblocks, ref_weights_1d, ref_weights_int, window_offsets)

    f32 = np.float32
    mp = D.size / 1e6
    H = D.shape[0]
    Dp, Rp = K.prep_paper(D, R, False)
    odi, odj = window_offsets(5, 1, forward=True)
    rR, rD, col = K.gamma_rows_pairs(Dp, Rp, odi, odj, 5, 1, True)
    g = float(rR.sum() / rD.sum())
    th = (f32(g), f32(2 * g), f32(2), f32(1))
    Dr, Rr = K.prep_ref(D, R, False)
    D0 = np.where(Dr == Dr, Dr, f32(0))
    gdi, gdj = window_offsets(1, 1)
    gdi, gdj = np.append(gdi, 0), np.append(gdj, 0)
    w1 = ref_weights_1d(6, "gaussian", 10.0)
    rdi, rdj, wq, shift = ref_weights_int(6, 4, "gaussian", 10.0)
    den = K.ref_den(Dr, Rr, w1, 6, 4)
    tr = (f32(0.67 * g), f32(2 * g), f32(g), f32(1), f32(2))
    stages = [
        ("paper: prep", lambda: K.prep_paper(D, R, False)),
        ("paper: gamma sums + column counts", lambda: K.gamma_rows_pairs(Dp, Rp, odi, odj, 5, 1, True)),
        ("paper: votes + merge + m + C", lambda: K.paper_conf_sym(Dp, Rp, col, odi, odj, 5, 1, *th, False,
                                                                  False, _nblocks(H))),
        ("ref: prep", lambda: K.prep_ref(D, R, False)),
        ("ref: gamma (3x3 means)", lambda: K.gamma_rows_clamped(D0, Rr, gdi, gdj)),
        ("ref: weight sums (separable)", lambda: K.ref_den(Dr, Rr, w1, 6, 4)),
        ("ref: against-votes + merge + C", lambda: K.ref_conf_sym(Dr, Rr, den, rdi, rdj, wq, 2.0 ** -shift, *tr,
                                                                  _nblocks(H))),
    ]
    for name, fn in stages:
        fn()
        wall, cpu, best = timeit(fn, reps)
        print(f"   {name:36s} {1e3 * wall / mp:7.2f} ms/MP wall (min {1e3 * best / mp:6.2f}), "
              f"{1e3 * cpu / mp:7.2f} ms/MP cpu")


if __name__ == "__main__":
    main()
