"""Scale-out benchmark: serial vs a 2-process pool vs a 2-worker local Dask cluster.

Generates KITTI-sized (375 x 1242) synthetic frames (confbench's procedural
renderer at half size, upsampled x2 with the GT scaled x2), runs the same
benchmark with each executor into separate folders, checks that the three
per_frame.csv files agree (timings aside) and prints frames/s and the speed-up
ratios measured in this one run. From the serial run's per-frame costs it also
prints an estimate of the wall time of SceneFlow's test set (4,370 frames of
960 x 540) x 4 input networks x the same methods on 32 workers.

    python benchmarks/scale.py [--frames 6] [--methods default|da,ddcv,ccnn] [--skip-dask]

``--methods default`` (the default) is the method set of a plain ``confbench run`` (every
registered method the runner picks automatically, resolved by ``confbench.run.resolve_methods``);
the warm-up run also prints the serial frames/s of that set per input, and the summary the
per-method share of the confidence time.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from confbench.results.compare import TIMING_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def make_kitti_like(root: Path, n: int) -> Path:
    import cv2

    from confbench.datasets.sample import render_scene
    from confbench.io.pfm import write_pfm

    kinds = ("planes", "sphere", "boxes")
    for sub in ("left", "right", "gt"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    for i in range(n):
        fid = f"{i:06d}_10"
        if (root / "gt" / f"{fid}.pfm").exists():
            continue
        sc = render_scene(kinds[i % 3], seed=100 + i, shape=(188, 621))
        for view in ("left", "right"):
            img = cv2.resize(sc[view], (1242, 375), interpolation=cv2.INTER_LINEAR)
            cv2.imwrite(str(root / view / f"{fid}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        gt = cv2.resize(sc["gt"], (1242, 375), interpolation=cv2.INTER_NEAREST) * (1242 / 621)
        write_pfm(root / "gt" / f"{fid}.pfm", gt.astype(np.float32))
    (root / "confbench-dataset.toml").write_text(
        'left = "left/{id}.png"\nright = "right/{id}.png"\ngt = "gt/{id}.pfm"\ngt_fmt = "pfm"\nndisp = 128\n')
    return root


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--methods", default="default",
                    help="'default' (a plain confbench run's method set) or a comma-separated list")
    ap.add_argument("--inputs", default="sgbm")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-dask", action="store_true")
    ap.add_argument("--keep", default=None, help="keep the run folders here")
    args = ap.parse_args(argv)

    import pandas as pd

    import confbench.run as runner
    from confbench.config import DatasetSpec, MethodSpec, RunConfig
    from confbench.executors import ProcessExecutor, SerialExecutor
    from confbench.timing import cpu_model

    if args.methods == "default":
        names = [m.name for m in runner.resolve_methods(RunConfig(datasets=[], inputs=[], methods=[], methods_auto=True))]
    else:
        names = args.methods.split(",")
    args.methods = ",".join(names)
    work = Path(args.keep or tempfile.mkdtemp(prefix="confbench-scale-"))
    data = make_kitti_like(work / "data", args.frames)
    cache = work / "shared-cache"

    def cfg():
        return RunConfig(datasets=[DatasetSpec(name="folder", root=str(data), label="kitti-like")],
                         inputs=[{"name": i} for i in args.inputs.split(",")],
                         methods=[MethodSpec(m) for m in args.methods.split(",")],
                         reldepth={"type": "simulated", "strength": 0.5}, warmup=0, repeats=1,
                         cache_dir=str(cache), save_maps=0)

    # fill the input/prior cache once so every executor measures the same work (confidence + metrics)
    print(f"machine: {cpu_model()}; frames: {args.frames} x 375x1242; inputs: {args.inputs}; methods: {args.methods}")
    t0 = time.perf_counter()
    runner.run(cfg(), work / "warm", progress=False, log=None)
    print(f"warm-up run (computes and caches SGBM inputs and priors): {time.perf_counter() - t0:.1f} s")

    execs = [("serial", SerialExecutor()), (f"processes x{args.workers}", ProcessExecutor(args.workers))]
    if not args.skip_dask:
        try:
            from confbench.dask_executor import DaskExecutor

            execs.append((f"dask x{args.workers}", DaskExecutor(workers=args.workers)))
        except Exception as exc:  # the [distributed] extra is optional
            print(f"dask: skipped ({exc})")
    n_tasks = args.frames * len(args.inputs.split(","))
    times, folders = {}, {}
    from confbench.errors import ConfbenchError

    for name, ex in execs:
        out = work / name.replace(" ", "_")
        shutil.rmtree(out, ignore_errors=True)
        t0 = time.perf_counter()
        try:
            runner.run(cfg(), out, executor=ex, progress=False, log=None)
        except ConfbenchError as exc:  # e.g. a method that cannot be sent to worker processes
            print(f"{name}: not run: {exc}")
            continue
        times[name] = time.perf_counter() - t0
        folders[name] = out
    base = pd.read_csv(folders["serial"] / "per_frame.csv").drop(columns=list(TIMING_COLUMNS), errors="ignore")
    print(f"\n{'executor':<16} {'wall s':>8} {'frames/s':>9} {'speed-up':>9}  per_frame.csv")
    for name in times:
        other = pd.read_csv(folders[name] / "per_frame.csv").drop(columns=list(TIMING_COLUMNS), errors="ignore")
        same = "identical" if other.equals(base) else "DIFFERENT"
        print(f"{name:<16} {times[name]:8.1f} {n_tasks / times[name]:9.3f} {times['serial'] / times[name]:9.2f}x  {same}")

    # paper estimate from the measured per-frame costs
    pf = pd.read_csv(folders["serial"] / "per_frame.csv")
    ok = pf[(pf.status == "ok") & (pf.method != "optimal")]
    per_task_s = times["serial"] / n_tasks
    method_s = ok.groupby(["frame", "input"]).time_ms.sum().mean() / 1e3
    mp_ratio = (960 * 540) / (375 * 1242)
    sf_tasks = 4370 * 4
    est = sf_tasks * per_task_s * mp_ratio / 32
    print(f"\nper task (1 frame x 1 input, all {len(args.methods.split(','))} methods): {per_task_s:.2f} s wall, "
          f"of which confidence methods {method_s:.2f} s")
    share = ok.groupby("method").time_ms.sum().sort_values(ascending=False)
    print("confidence time by method (serial run, share of the total): " +
          ", ".join(f"{m} {100 * t / share.sum():.0f}%" for m, t in share.items() if t / share.sum() >= 0.01))
    print(f"estimate: SceneFlow test (4,370 frames, 960x540) x 4 inputs = {sf_tasks} tasks on 32 workers of this CPU "
          f"kind: {est / 60:.1f} min (+ input matching/prior inference, which the warm cache excluded here); "
          f"serially on this machine: {sf_tasks * per_task_s * mp_ratio / 3600:.1f} h")
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
