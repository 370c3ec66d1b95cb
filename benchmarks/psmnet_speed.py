"""PSMNet time per megapixel: onnxruntime (confbench/models/psmnet.onnx) vs torch, same process.

    python benchmarks/psmnet_speed.py [--size 375x1242] [--threads 2] [--repeats 3]
        [--checkpoint ../shared/models/psmnet-kitti2015/pretrained_model_KITTI2015.tar]
        [--left L.png --right R.png] [--no-rss]

Needs torch and the reference checkpoint (the torch side; see baselines/README.md). The
input is a KITTI-sized pair (random images, or ``--left/--right``), padded as the ``psmnet``
input does (top/right to a multiple of 16: 375x1242 -> 384x1248). Runs are interleaved
(torch, onnx, torch, onnx, ...) after one warm-up each; prints the median wall and CPU
seconds, ms/MP of the *original* frame size, the ratio onnx/torch, the ONNX file size and,
unless ``--no-rss``, the peak RSS of each runtime measured in a fresh subprocess doing one
frame. ``torch`` = the reference forward (disparity only); ``onnx`` = the shipped graph
with every output the input uses (disparity + peak, entropy, ratio, std, mad; not logp).
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DEFAULT_CKPT = ROOT.parent / "shared" / "models" / "psmnet-kitti2015" / "pretrained_model_KITTI2015.tar"
STATS = ["disparity", "peak", "entropy", "ratio", "std", "mad"]


def _pair(a):
    if a.left:
        from confbench.io.images import read_image

        return read_image(a.left), read_image(a.right)
    h, w = (int(v) for v in a.size.lower().split("x"))
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    return left, np.roll(left, -8, axis=1)


def _runners(a, which):
    from confbench.inputs.psmnet import normalise, pad_for_psmnet  # no torch import for the onnx side

    left, right = _pair(a)
    L, _ = pad_for_psmnet(normalise(left))
    R, _ = pad_for_psmnet(normalise(right))
    out = {}
    if "torch" in which:
        import torch

        from baselines.psmnet import load_psmnet

        torch.set_num_threads(a.threads)
        net = load_psmnet(a.checkpoint)
        tl, tr = torch.from_numpy(L), torch.from_numpy(R)

        def run_torch():
            with torch.no_grad():
                return net(tl, tr).numpy()
        out["torch"] = run_torch
    if "onnx" in which:
        from confbench.models.sessions import get_session

        sess = get_session(a.onnx, threads=a.threads, what="PSMNet ONNX model")
        out["onnx"] = lambda: sess.run(STATS, {"left": L, "right": R})[0]
    return out, left.shape[:2], L.shape[2:]


def _peak_rss_mib() -> float:
    from confbench.memory import peak_rss_mb

    return peak_rss_mb()


def _rss_child(a, which) -> float:
    cmd = [sys.executable, __file__, "--rss-only", which, "--size", a.size, "--threads", str(a.threads),
           "--checkpoint", str(a.checkpoint), "--onnx", str(a.onnx)]
    if a.left:
        cmd += ["--left", a.left, "--right", a.right]
    res = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return float(res.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", default="375x1242", help="HxW of the random pair")
    ap.add_argument("--left"), ap.add_argument("--right")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--checkpoint", type=Path, default=DEFAULT_CKPT)
    ap.add_argument("--onnx", type=Path, default=ROOT / "confbench" / "models" / "psmnet.onnx")
    ap.add_argument("--no-rss", action="store_true")
    ap.add_argument("--rss-only", choices=["torch", "onnx"], help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if not a.checkpoint.is_file():
        ap.error(f"{a.checkpoint}: PSMNet checkpoint not found (see baselines/README.md, PSMNet)")
    if a.rss_only:
        runs, _, _ = _runners(a, [a.rss_only])
        runs[a.rss_only]()
        print(_peak_rss_mib())
        return 0
    runs, shape, padded = _runners(a, ["torch", "onnx"])
    mp = shape[0] * shape[1] / 1e6
    wall = {k: [] for k in runs}
    cpu = {k: [] for k in runs}
    res = {}
    for k, fn in runs.items():
        res[k] = fn()  # warm-up
    for _ in range(a.repeats):
        for k, fn in runs.items():
            c0, t0 = time.process_time(), time.perf_counter()
            fn()
            wall[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
    print(f"PSMNet {shape[0]}x{shape[1]} (padded {padded[0]}x{padded[1]}), threads={a.threads}, "
          f"{a.repeats} interleaved repeats after 1 warm-up; load average {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} cores")
    for k in runs:
        w, c = statistics.median(wall[k]), statistics.median(cpu[k])
        print(f"  {k:5s} wall {w:7.2f} s  cpu {c:7.2f} s  {1000 * w / mp:9.0f} ms/MP")
    r = statistics.median(wall["onnx"]) / statistics.median(wall["torch"])
    rc = statistics.median(cpu["onnx"]) / statistics.median(cpu["torch"])
    print(f"  onnx/torch: wall {r:.2f}x, cpu {rc:.2f}x; max |onnx - torch| disparity "
          f"{float(np.abs(res['onnx'] - res['torch']).max()):.4f} px")
    print(f"  psmnet.onnx {a.onnx.stat().st_size / 1e6:.1f} MB")
    if not a.no_rss:
        for k in ("torch", "onnx"):
            print(f"  peak RSS {k:5s} {_rss_child(a, k):7.0f} MiB (fresh process, one frame)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
