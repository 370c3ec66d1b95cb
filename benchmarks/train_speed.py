"""How long the official CCNN schedule (595,140 steps of batch 64, SGD) takes on this machine.

Times ``--steps`` optimiser steps of ``confbench train ccnn``'s own code (the package's
:class:`~confbench.training.sampling.Patches` sampler and :func:`~confbench.training.loop.step`,
SGD lr 0.003, one torch thread by default) after a warm-up, on frames rendered by the bundled
sample's scene generator (the sampling cost does not depend on the frames' content), and
extrapolates linearly to the preset's 595,140 steps: wall clock and this process's CPU time::

    python benchmarks/train_speed.py [--steps 500] [--threads 1]

Needs torch (the ``baselines`` extra).
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def frames(n: int = 2, shape=(375, 1242)):
    from confbench.datasets.sample import render_scene
    from confbench.training.data import TrainingFrame

    out = []
    rng = np.random.default_rng(0)
    for i in range(n):
        sc = render_scene(("planes", "boxes")[i % 2], seed=i, shape=shape)
        gt = sc["gt"].astype(np.float32)
        disp = gt + rng.normal(0, 2, gt.shape).astype(np.float32)
        disp[rng.random(gt.shape) < 0.1] = np.nan
        out.append(TrainingFrame(f"render/{i}", disp, gt, sc["left"], sc["right"]))
    return out


def main(argv=None) -> int:
    import torch

    from confbench.training.loop import build_model, optimizers, sampler, step
    from confbench.training.schedules import get_schedule

    ap = argparse.ArgumentParser(prog="python benchmarks/train_speed.py")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    sched = get_schedule("ccnn", "official")
    model = build_model("ccnn").train()
    opts = optimizers("ccnn", model, sched)
    src = sampler("ccnn", frames(), np.random.default_rng(0))
    for _ in range(a.warmup):
        step("ccnn", model, opts, src, sched.batch, "ccnn")
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(a.steps):
        step("ccnn", model, opts, src, sched.batch, "ccnn")
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = sched.iterations
    print(f"{a.steps} steps of batch {sched.batch} ({a.threads} torch thread(s)): wall {wall:.2f} s "
          f"({a.steps / wall:.1f} steps/s), CPU {cpu:.2f} s")
    print(f"official CCNN schedule ({n:,} steps), extrapolated: {n * wall / a.steps / 3600:.2f} h wall, "
          f"{n * cpu / a.steps / 3600:.2f} h CPU")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
