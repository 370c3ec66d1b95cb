"""Results store at SceneFlow scale: disk per pixel per method, summarize time and peak memory,
serial and as a Dask reduction, per store mode (issue #25).

Synthetic SceneFlow-test-like data: ``--frames`` frames (default 4,370, SceneFlow's test split)
at 540 x 960, dense float GT with ~90 % of the pixels evaluated (disp < 192), ``--inputs`` input
networks with float (PFM-like) predictions of four error levels, and a method set mixing
tie-heavy and continuous confidences, cheap to make:

    vote121   a DDCV-like vote share k/120 (121 distinct values)
    lrc-int   an integer left-right-like score (64 values)
    binary    a two-valued flag
    sigmoid   a CNN-like sigmoid output (continuous float32)
    lognorm   a variance-like continuous score

Tasks are not run through the methods: ``--distinct`` base frames per input are synthesised once
(errors, GT, confidences, per-frame rows from :func:`confbench.metrics.pooling.frame_result`),
their payloads encoded once per store mode by :mod:`confbench.results.store`, and frame i of an
input is written through the results writer (:func:`confbench.results.folder.write_task`) with the
payloads of base i % distinct; run.json is a real manifest, so ``summarize`` and the statistics
step are the production code. Disk figures are the payload (``.npz``) bytes and, separately, the
json records; "pixel-method pairs" = evaluated pixels x methods.

Then, per store mode and per executor: ``summarize`` (pooled curves + bootstrap statistics) in a
fresh subprocess with its peak RSS sampled (:class:`confbench.memory.RSSSampler`), serially and
with ``--workers`` Dask workers (the driver's and the largest worker's peak). The summaries of the
modes are compared cell by cell (every AUC-like number equal to 1e-9 relative).

    python benchmarks/store_scale.py --frames 218 --work /tmp/store-scale        # 5 % of the split
    python benchmarks/store_scale.py --frames 4370 --work /big/disk              # the full split
    python benchmarks/store_scale.py --frames 8 --quick                          # seconds, smoke test
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SHAPE = (540, 960)
EVAL_SHARE = 0.9
SIGMA = (0.5, 0.8, 1.2, 2.0)
METHODS = {"vote121": "tie-heavy", "lrc-int": "tie-heavy", "binary": "tie-heavy",
           "sigmoid": "continuous", "lognorm": "continuous"}


def synth_frame(rng, sigma: float):
    """(err, gt, {method: oriented float32 confidence}) at the evaluated pixels of one frame."""
    n = int(SHAPE[0] * SHAPE[1] * EVAL_SHARE)
    kind = rng.random(n)
    err = np.abs(rng.normal(0, sigma, n))
    err = np.where(kind > 0.8, np.abs(rng.normal(0, 3 * sigma, n)), err)
    err = np.where(kind > 0.95, rng.uniform(0, 40, n), err).astype(np.float32)
    yy = np.linspace(5, 150, n).astype(np.float32)
    gt = (yy + rng.normal(0, 2, n)).clip(0.5, 191).astype(np.float32)
    conf = {
        "vote121": np.round(120 * np.clip(1 - err / 8 + rng.normal(0, 0.15, n), 0, 1)) / 120,
        "lrc-int": -np.minimum(np.round(err + 2 * np.abs(rng.normal(0, 1, n))), 63),
        "binary": ((err < 2) ^ (rng.random(n) < 0.15)).astype(np.float32),
        "sigmoid": 1 / (1 + np.exp(-(3 - 1.5 * err + rng.normal(0, 1, n)))),
        "lognorm": -(err + 0.5) * np.exp(rng.normal(0, 0.5, n)),
    }
    return err, gt, {k: v.astype(np.float32) for k, v in conf.items()}


def make_bases(inputs: int, distinct: int, protocol, modes):
    """Per (input, base): payloads per mode and the per-frame rows (frame part and methods)."""
    from confbench.metrics.pooling import frame_result
    from confbench.metrics.protocol import prepare_confidence
    from confbench.results.records import scalar_results
    from confbench.results.store import frame_payload, method_payload

    bases = {}
    for j in range(inputs):
        for b in range(distinct):
            rng = np.random.default_rng(1000 * j + b)
            err, gt, confs = synth_frame(rng, SIGMA[j % len(SIGMA)])
            opt = frame_result(err, None, protocol, gt=gt)
            rows = {"optimal": {**scalar_results(opt), "auc": opt.get("opt_auc")}}
            pay = {m: {"frame": frame_payload(err, gt, protocol, m)} for m in modes}
            for name, c in confs.items():
                c = prepare_confidence(c)
                rows[name] = scalar_results(frame_result(err, c, protocol, gt=gt))
                for m in modes:
                    pay[m][name] = method_payload(c, err, gt, protocol, m)
            bases[j, b] = {"rows": rows, "payload": pay, "n": int(err.size),
                           "epe": float(err.astype(np.float64).mean())}
    return bases


def write_folder(out: Path, frames: int, inputs: int, distinct: int, bases, protocol, mode: str) -> dict:
    """A results folder of frames x inputs tasks with the given store mode; returns its sizes."""
    from confbench.results.folder import write_run_json, write_task
    from confbench.results.records import OPTIMAL, FrameResult, MethodResult, TaskResult

    if out.exists():
        shutil.rmtree(out)
    manifest = []
    t0 = time.perf_counter()
    for j in range(inputs):
        for i in range(frames):
            base = bases[j, i % distinct]
            fid = f"f{i:05d}"
            rel = f"sceneflow/net-{j}/{fid}"
            common = {"dataset": "sceneflow", "input": f"net-{j}", "frame": fid, "height": SHAPE[0], "width": SHAPE[1],
                      "n_gt": base["n"], "n_eval": base["n"], "coverage": 1.0, "input_epe": base["epe"],
                      "input_bad3": np.nan, "input_d1": np.nan, "status": "ok", "reason": ""}
            fr = FrameResult(key=f"k-{rel}", task=rel, row={**common, "method": OPTIMAL, "family": "optimal",
                                                                **base["rows"]["optimal"]},
                             payload=base["payload"][mode]["frame"])
            res = TaskResult(fr)
            for name, fam in METHODS.items():
                res.methods[name] = MethodResult(label=name, key=f"k-{rel}-{name}",
                                                 row={**common, "method": name, "family": fam,
                                                      **base["rows"][name], "ms_per_mp": np.nan},
                                                 payload=base["payload"][mode][name])
            write_task(out, rel, res)
            manifest.append({"dir": rel, "dataset": "sceneflow", "input": f"net-{j}", "frame": fid,
                             "methods": list(METHODS)})
    write_run_json(out, {"status": "complete", "protocol": protocol.to_dict(), "manifest": manifest,
                         "method_order": list(METHODS), "config": {"store": mode, "n_boot": 200},
                         "methods": {m: {"family": f} for m, f in METHODS.items()}})
    npz = sum(f.stat().st_size for f in (out / "tasks").rglob("*.npz"))
    js = sum(f.stat().st_size for f in (out / "tasks").rglob("*.json"))
    pairs = sum(bases[j, i % distinct]["n"] for j in range(inputs) for i in range(frames)) * len(METHODS)
    return {"write_s": time.perf_counter() - t0, "payload_bytes": npz, "json_bytes": js, "pixel_method_pairs": pairs,
            "payload_b_per_px_method": npz / pairs, "with_json_b_per_px_method": (npz + js) / pairs}


SUMMARIZE_CHILD = r"""
import json, sys, time, threading
from confbench.memory import RSSSampler
from confbench.results import summarize
out, workers = sys.argv[1], int(sys.argv[2])
pool = worker_peak = None
with RSSSampler(interval=0.05) as s:
    if workers:
        from confbench.results.dask_pool import DaskPool
        pool = DaskPool(workers=workers, frames_per_partition=int(sys.argv[3]))
        s.set_phase("cluster up")
    t0 = time.perf_counter()
    s.set_phase("summarize")
    summarize(out, progress=False, pool=pool)
    dt = time.perf_counter() - t0
    s.set_phase("done")
if pool is not None:
    from confbench.memory import maxrss_mb
    worker_peak = max(pool.client.run(maxrss_mb).values())
    pool.close()
print(json.dumps({"summarize_s": dt, "peak_rss_mb": s.peaks.get("summarize"), "worker_peak_rss_mb": worker_peak}))
"""


def time_summarize(out: Path, workers: int, fpp: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", SUMMARIZE_CHILD, str(out), str(workers), str(fpp)],
                       capture_output=True, text=True, env=env)
    if r.returncode != 0:
        raise SystemExit(f"summarize of {out} failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def compare(a: Path, b: Path) -> dict:
    import pandas as pd

    sa, sb = pd.read_csv(a / "summary.csv"), pd.read_csv(b / "summary.csv")
    num = [c for c in sa.columns if c != "ms_per_mp" and pd.api.types.is_numeric_dtype(sa[c])]
    x, y = sa[num].to_numpy(float), sb[num].to_numpy(float)
    both = np.isfinite(x) & np.isfinite(y)
    rel = np.abs(x[both] - y[both]) / np.maximum(np.abs(y[both]), 1e-300)
    return {"cells": int(both.sum()), "max_rel_diff": float(rel.max()) if rel.size else 0.0,
            "nan_pattern_equal": bool(np.array_equal(np.isfinite(x), np.isfinite(y)))}


def machine() -> dict:
    model, flags = "", set()
    try:
        lines = open("/proc/cpuinfo").read().splitlines()
        model = next(x.split(":", 1)[1].strip() for x in lines if x.startswith("model name"))
        flags = set(next(x.split(":", 1)[1].split() for x in lines if x.startswith("flags")))
    except (OSError, StopIteration):
        pass
    isa = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else platform.machine()
    return {"cpu": model or platform.processor(), "isa": isa, "cores": os.cpu_count(),
            "python": platform.python_version()}


def main(argv=None) -> int:
    from confbench.metrics.protocol import get_protocol

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=4370)
    ap.add_argument("--inputs", type=int, default=4)
    ap.add_argument("--distinct", type=int, default=8, help="distinct synthetic frames per input (reused cyclically)")
    ap.add_argument("--workers", type=int, default=2, help="Dask workers for the cluster summarize (0: skip)")
    ap.add_argument("--frames-per-partition", type=int, default=32)
    ap.add_argument("--protocol", default="default")
    ap.add_argument("--modes", default="exact,pixels")
    ap.add_argument("--work", default="/tmp/confbench-store-scale")
    ap.add_argument("--json", default=None, help="write every figure to this json file")
    ap.add_argument("--quick", action="store_true", help="2 inputs, 2 distinct frames, no cluster")
    ap.add_argument("--measure", nargs="+", default=None, metavar="RUN",
                    help="only measure existing results folders: payload bytes per evaluated pixel per method")
    a = ap.parse_args(argv)
    if a.measure:
        for run in a.measure:
            print(json.dumps({"run": run, **measure_folder(Path(run))}), flush=True)
        return 0
    if a.quick:
        a.inputs, a.distinct, a.workers = 2, 2, 0
    protocol = get_protocol(a.protocol)
    modes = a.modes.split(",")
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    bases = make_bases(a.inputs, a.distinct, protocol, modes)
    report = {"command": "python benchmarks/store_scale.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "machine": machine(),
              "frames": a.frames, "inputs": a.inputs, "shape": SHAPE, "methods": METHODS,
              "protocol": protocol.name, "synth_s": time.perf_counter() - t0, "modes": {}}
    old = 8 / len(METHODS) + 4        # RESULTS_FORMAT <= 3: float32 err + gt per frame, conf per method
    print(f"{a.frames} frames x {a.inputs} inputs x {len(METHODS)} methods at {SHAPE[0]}x{SHAPE[1]}, "
          f"protocol {protocol.name}; previous layout (uncompressed err, gt, conf): {old:.2f} B/pixel/method (computed); "
          f"{report['machine']}", flush=True)
    for mode in modes:
        out = work / f"run-{mode}"
        sizes = write_folder(out, a.frames, a.inputs, a.distinct, bases, protocol, mode)
        rec = {**sizes, "serial": time_summarize(out, 0, a.frames_per_partition)}
        shutil.copy(out / "summary.csv", work / f"summary-{mode}-serial.csv")
        if a.workers:
            rec["dask"] = {**time_summarize(out, a.workers, a.frames_per_partition), "workers": a.workers}
        report["modes"][mode] = rec
        print(f"[{mode}] written in {sizes['write_s']:.0f} s; payload {sizes['payload_b_per_px_method']:.3f} B/pixel/method "
              f"({sizes['payload_bytes'] / 2**20:.0f} MiB for {sizes['pixel_method_pairs'] / 1e6:.0f} M pixel-method "
              f"pairs; with json records {sizes['with_json_b_per_px_method']:.3f}); summarize serial "
              f"{rec['serial']['summarize_s']:.1f} s, peak {rec['serial']['peak_rss_mb']:.0f} MiB"
              + (f"; Dask x{a.workers} {rec['dask']['summarize_s']:.1f} s, driver peak "
                 f"{rec['dask']['peak_rss_mb']:.0f} MiB, worker peak {rec['dask']['worker_peak_rss_mb']:.0f} MiB"
                 if a.workers else ""), flush=True)
        scale = 4370 / a.frames
        print(f"[{mode}] extrapolated to 4,370 frames x {a.inputs} inputs (linear in frames, not measured): "
              f"{sizes['payload_bytes'] * scale / 2**30:.0f} GiB, serial summarize "
              f"{rec['serial']['summarize_s'] * scale / 3600:.1f} h", flush=True)
    if len(modes) > 1:
        ref = work / f"summary-{modes[-1]}-serial.csv"
        for mode in modes[:-1]:
            c = compare_csv(work / f"summary-{mode}-serial.csv", ref)
            report["modes"][mode]["vs_" + modes[-1]] = c
            print(f"[{mode}] summary.csv vs {modes[-1]}: {c['cells']} numeric cells, max relative difference "
                  f"{c['max_rel_diff']:.2e}, NaN pattern equal: {c['nan_pattern_equal']}")
    if a.json:
        Path(a.json).write_text(json.dumps(report, indent=1, default=float))
    return 0


def measure_folder(out: Path) -> dict:
    """Payload and json bytes of a results folder's tasks per (evaluated pixel x method with a
    result), read from the task records (a folder whose run was stopped counts its finished tasks)."""
    pairs = npz = js = tasks = 0
    methods = set()
    for fj in (out / "tasks").rglob("frame.json"):
        d, fr = fj.parent, json.loads(fj.read_text())
        if fr["row"].get("status") != "ok":
            continue
        tasks += 1
        for mj in d.glob("m-*.json"):
            m = json.loads(mj.read_text())
            if m["row"].get("status") == "ok":
                pairs += fr["row"]["n_eval"]
                methods.add(m["label"])
        npz += sum(f.stat().st_size for f in d.glob("*.npz"))
        js += sum(f.stat().st_size for f in d.glob("*.json"))
    mode = json.loads((out / "run.json").read_text()).get("config", {}).get("store", "exact")
    return {"store": mode, "tasks": tasks, "methods": len(methods), "pixel_method_pairs": pairs,
            "payload_bytes": npz, "json_bytes": js, "payload_b_per_px_method": npz / pairs if pairs else None,
            "with_json_b_per_px_method": (npz + js) / pairs if pairs else None,
            "previous_layout_b_per_px_method": 8 / len(methods) + 4 if methods else None}


def compare_csv(a: Path, b: Path) -> dict:
    tmp_a, tmp_b = a.parent / "cmp-a", b.parent / "cmp-b"
    for t, src in ((tmp_a, a), (tmp_b, b)):
        t.mkdir(exist_ok=True)
        shutil.copy(src, t / "summary.csv")
    return compare(tmp_a, tmp_b)


if __name__ == "__main__":
    raise SystemExit(main())
