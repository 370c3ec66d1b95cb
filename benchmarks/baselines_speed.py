"""Time per megapixel of the ONNX baselines (ccnn, lgc, otb) with onnxruntime.

    python benchmarks/baselines_speed.py [--size 375x1242] [--threads 1] [--providers cpu] [--repeats 3]

Prints one line per model: ms/MP (median of ``--repeats`` runs after one warm-up),
the intra-op thread count and the execution provider actually used. Input:
random disparities (5-60 px, 5 % NaN) and a random RGB image of the given size.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from confbench.frame import Inputs
from confbench.methods import get_method
from confbench.methods import onnx_models as om


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", default="375x1242", help="HxW")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--providers", default="cpu", help="cpu, cuda or onnxruntime provider names")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tile", type=int, default=None)
    ap.add_argument("--models", default="ccnn,lgc,otb")
    a = ap.parse_args(argv)
    h, w = (int(v) for v in a.size.lower().split("x"))
    rng = np.random.default_rng(0)
    d = (rng.random((h, w)) * 55 + 5).astype(np.float32)
    d[rng.random((h, w)) < 0.05] = np.nan
    inp = Inputs(disparity=d, left_image=rng.integers(0, 256, (h, w, 3), dtype=np.uint8))
    mp = h * w / 1e6
    for name in a.models.split(","):
        m = get_method(name, threads=a.threads, providers=a.providers, tile=a.tile)
        m(inp)  # warm-up (session creation, allocation)
        ts = []
        for _ in range(a.repeats):
            t = time.perf_counter()
            m(inp)
            ts.append(time.perf_counter() - t)
        sess = om.get_session(om.default_model_path(name), a.threads, a.providers)
        print(f"{name:5s} {1000 * np.median(ts) / mp:9.1f} ms/MP  ({h}x{w}, threads={a.threads}, "
              f"provider={sess.get_providers()[0]}, tile={a.tile})", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
