"""Speed of the ``sednet-head`` confidence method: ms per megapixel.

    python benchmarks/sednet_speed.py              # 375x1242 and 1000x1000, 15 repeats
    python benchmarks/sednet_speed.py --quick      # 3 repeats
    python benchmarks/sednet_speed.py --threads 0  # onnxruntime's default thread count

What is timed is the uncertainty part only, as SEDNet's paper reports it: the
six features from a (4, H, W) disparity stack (NumPy), the one onnxruntime
call of the per-pixel MLP on the whole image, and the full method call
(features + ONNX + NaN handling). Computing the stack itself (SGBM at four
scales, or a network's multi-scale outputs) is not included. Inputs are
synthetic (a smooth disparity, coarser levels with growing noise, 5 % NaN);
the head's cost does not depend on the values. The first call (session
creation) is a warm-up and is not timed. Reported: median and best wall
time over the repeats (ms / MP) and the median process CPU time
(``time.process_time``, all threads) as a load indicator.
"""
from __future__ import annotations

import argparse
import os

import numpy as np

from confbench.timing import time_call


def make_stack(H, W, seed=0):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    base = 40 + 20 * np.sin(x / 37.0) + 10 * np.cos(y / 23.0)
    stack = np.stack([base + rng.normal(0, s, (H, W)) for s in (0.0, 0.5, 1.5, 4.0)]).astype(np.float32)
    stack[rng.random(stack.shape) < 0.05] = np.nan
    return stack


def timeit(fn, repeats):
    """(wall median, ...) of ``repeats`` timed calls, via confbench's timing harness (no warm-up here)."""
    _, st = time_call(fn, warmup=0, repeats=repeats)
    return st["median_s"], st["min_s"], st["cpu_median_s"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="3 repeats")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--sizes", default="375x1242,1000x1000")
    ap.add_argument("--threads", type=int, default=1, help="onnxruntime intra-op threads (0 = its default)")
    args = ap.parse_args(argv)

    import onnxruntime as ort

    from confbench.frame import Inputs
    from confbench.methods import get_method
    from confbench.methods.sednet import DEFAULT_MODEL, run_head, sednet_features
    from confbench.timing import cpu_model

    reps = args.repeats or (3 if args.quick else 15)
    method = get_method("sednet-head", threads=args.threads)
    print(f"sednet-head: {DEFAULT_MODEL.name}, onnxruntime {ort.__version__}, intra-op threads "
          f"{args.threads or 'default'}, cpu: {cpu_model()} x{os.cpu_count()}, "
          f"load avg: {os.getloadavg()[0]:.2f}")
    print(f"{'part':10s} {'size':>10s} {'ms/MP':>8s} {'min ms/MP':>9s} {'cpu ms/MP':>9s}")
    for size in args.sizes.split(","):
        H, W = (int(s) for s in size.lower().split("x"))
        stack = make_stack(H, W)
        inputs = Inputs(disparity=stack[0], stack=stack)
        feats, _ = sednet_features(stack)
        mp = H * W / 1e6
        parts = (("features", lambda: sednet_features(stack)),
                 ("onnx", lambda: run_head(feats, DEFAULT_MODEL, args.threads)),
                 ("method", lambda: method(inputs)))
        for name, fn in parts:
            fn()  # warm-up (session creation, page faults)
            wall, best, cpu = timeit(fn, reps)
            print(f"{name:10s} {size:>10s} {1e3 * wall / mp:8.2f} {1e3 * best / mp:9.2f} {1e3 * cpu / mp:9.2f}")
    print(f"load avg after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
