"""Speed of the ROC metrics on KITTI-sized frames (375 x 1242, all pixels evaluated).

    python benchmarks/metrics_speed.py            # 15 repeats
    python benchmarks/metrics_speed.py --quick    # 5 repeats

Prints the median wall time per frame (ms) of ``roc_curve`` (exact / sort
ties), ``optimal_curve``, ``frame_result`` (curve + optimal + AUCs) and of the
pooled ``CurveAccumulator`` (per frame: ``add`` + its share of ``result()``,
over 8 frames, in memory and spilled to .npy), for continuous confidences and
for DDCV-like quantised ones (121 levels). The naive reference, timed in the
same run on the same data, is SEDNet's script arithmetic: ``argsort`` of the
uncertainty, then ``mean(err[order[:k]])`` for each of the 20 prefixes (once
for the curve, once more for the optimal curve in the frame_result
comparison). Results are checked to agree with the reference (max |diff|).
The first call of every function (numba JIT / cache load) is not timed.
"""
from __future__ import annotations

import argparse

import numpy as np

from confbench.metrics.pooling import CurveAccumulator, frame_result
from confbench.metrics.protocol import get_protocol
from confbench.metrics.roc import optimal_curve, roc_curve

H, W = 375, 1242


def naive_curve(err, conf, steps=20):
    """SEDNet-style: argsort by uncertainty (-conf), the mean of each truncated prefix."""
    order = np.argsort(-conf)
    n = err.size
    out = [0.0]
    for idx in np.linspace(0, n, steps + 1)[1:]:
        out.append(float(np.mean(err[order[: int(idx)]], dtype=np.float64)))
    return np.array(out)


def timeit(fn, repeats):
    """Median ms of ``repeats`` calls after one warm-up (JIT, caches), via confbench's timing harness."""
    from confbench.timing import time_call

    return time_call(fn, warmup=1, repeats=repeats)[1]["median_s"] * 1e3


def make(rng, quantised):
    err = np.abs(rng.standard_t(2, H * W)).astype(np.float32)
    conf = (-err + rng.normal(0, 1.0, H * W)).astype(np.float32)
    if quantised:
        lo, hi = np.percentile(conf, [1, 99])
        conf = np.round(np.clip((conf - lo) / (hi - lo), 0, 1) * 120).astype(np.float32)
    return err, conf


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    reps = 5 if args.quick else 15
    rng = np.random.default_rng(0)
    print(f"frame {H}x{W} = {H * W} pixels; median of {reps} repeats; ms per frame")
    print(f"{'confidence':<12}{'what':<34}{'ms':>9}{'naive ms':>10}{'speed-up':>10}{'max|diff|':>11}")
    for quantised in (False, True):
        err, conf = make(rng, quantised)
        label = "121 levels" if quantised else "continuous"
        t_naive = timeit(lambda: naive_curve(err, conf), reps)
        ref = naive_curve(err, conf)
        t_naive_pair = timeit(lambda: (naive_curve(err, conf), naive_curve(err, -err)), reps)
        frames = [make(rng, quantised) for _ in range(8)]
        rows = [
            ("roc_curve ties=exact", lambda: roc_curve(err, conf, ties="exact"), t_naive,
             None if quantised else roc_curve(err, conf, ties="exact")),
            ("roc_curve ties=sort", lambda: roc_curve(err, conf, ties="sort"), t_naive,
             None if quantised else roc_curve(err, conf, ties="sort")),
            ("optimal_curve", lambda: optimal_curve(err), t_naive, None),
            ("frame_result (curve+optimal)", lambda: frame_result(err, conf, "default"), t_naive_pair, None),
        ]
        for what, fn, tn, got in rows:
            t = timeit(fn, reps)
            diff = f"{np.abs(got - ref).max():.1e}" if got is not None else "ties"
            print(f"{label:<12}{what:<34}{t:9.2f}{tn:10.2f}{tn / t:10.1f}{diff:>11}")
        for budget, name in ((10 ** 10, "in memory"), (1, "spilled")):
            def pooled():
                acc = CurveAccumulator(get_protocol("default"), memory_budget=budget)
                for e, c in frames:
                    acc.add(e, c)
                r = acc.result()
                acc.close()
                return r
            t = timeit(pooled, max(2, reps // 3)) / len(frames)
            print(f"{label:<12}{'accumulator pooled, ' + name:<34}{t:9.2f}{t_naive_pair:10.2f}"
                  f"{t_naive_pair / t:10.1f}{'':>11}")


if __name__ == "__main__":
    main()
