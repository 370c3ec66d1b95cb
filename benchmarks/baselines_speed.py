"""Time per megapixel of the ONNX baselines (fp32 and int8), and an audit of session settings.

    python benchmarks/baselines_speed.py [--size 375x1242] [--threads 1] [--repeats 3]
    python benchmarks/baselines_speed.py --models ccnn,otb --threads 2
    python benchmarks/baselines_speed.py --audit ccnn        # optimisation levels x threads x spinning
    python benchmarks/baselines_speed.py --memory lgc --size 1000x1000   # peak RSS, auto / untiled

Default: each fp32 model and its int8 variant (``NAME-int8``, made by ``baselines/quantize.py``)
run **interleaved** (one call of each per repeat, after one warm-up) through the confbench
method (so padding, tiling and the session factory ``confbench/models/sessions.py`` are included).
Printed: median wall time and median process CPU time (``time.process_time``, all threads;
on a shared machine the wall time includes waiting for a core) in ms/MP, and the int8 speed-up
(wall and CPU). Input: random disparities (5-60 px, 5 % NaN) and a random RGB image.

``--audit MODEL``: the raw onnxruntime session (no confbench code) under each graph
optimisation level, intra-op thread count and spinning policy, interleaved.
``--memory MODEL``: peak resident memory of one call in a fresh subprocess per setting.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np


def _inputs(h, w):
    from confbench.frame import Inputs

    rng = np.random.default_rng(0)
    d = (rng.random((h, w)) * 55 + 5).astype(np.float32)
    d[rng.random((h, w)) < 0.05] = np.nan
    return Inputs(disparity=d, left_image=rng.integers(0, 256, (h, w, 3), dtype=np.uint8))


def _interleaved(fns, repeats):
    res = {k: ([], []) for k in fns}
    for f in fns.values():
        f()  # warm-up: session creation, allocation
    for _ in range(repeats):
        for k, f in fns.items():
            c0, t0 = time.process_time(), time.perf_counter()
            f()
            res[k][0].append(time.perf_counter() - t0)
            res[k][1].append(time.process_time() - c0)
    return {k: (statistics.median(w), statistics.median(c)) for k, (w, c) in res.items()}


def speed(a, h, w):
    from confbench.methods import get_method
    from confbench.methods import onnx_models as om

    inp = _inputs(h, w)
    mp = h * w / 1e6
    for name in a.models.split(","):
        names = [name] + ([f"{name}-int8"] if om.default_model_path(f"{name}-int8").is_file() else [])
        ms = {n: get_method(n, threads=a.threads, providers=a.providers, tile=a.tile) for n in names}
        st = _interleaved({n: (lambda m=m: m(inp)) for n, m in ms.items()}, a.repeats)
        sess = om.get_session(om.default_model_path(name), a.threads, a.providers)
        for n in names:
            wall, cpu = st[n]
            extra = ""
            if n != name:
                extra = (f"  int8 speed-up {st[name][0] / wall:.2f}x (wall), "
                         f"{st[name][1] / cpu:.2f}x (cpu)")
            print(f"{n:10s} {1e3 * wall / mp:9.1f} ms/MP wall {1e3 * cpu / mp:9.1f} ms/MP cpu  "
                  f"({h}x{w}, threads={a.threads}, provider={sess.get_providers()[0]}){extra}", flush=True)


def audit(a, h, w):
    import onnxruntime as ort

    from confbench.methods import onnx_models as om

    name = a.audit
    spec = om._spec(name.replace("-int8", "") if name.endswith("-int8") else name, om.default_model_path(name))
    x = om._prepare(_inputs(h, w), spec, name)
    levels = {"disable": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
              "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
              "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
              "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL}
    fns = {}
    for lv, level in levels.items():
        for th in (1, 2):
            for spin in ("1", "0"):
                so = ort.SessionOptions()
                so.graph_optimization_level = level
                so.intra_op_num_threads = th
                so.inter_op_num_threads = 1
                so.enable_cpu_mem_arena = False
                so.add_session_config_entry("session.intra_op.allow_spinning", spin)
                s = ort.InferenceSession(str(om.default_model_path(name)), so, providers=["CPUExecutionProvider"])
                feed = om._split_planes(np.pad(x, ((0, 0), (spec["pad"],) * 2, (spec["pad"],) * 2))
                                        if spec["pad"] else x, spec, s)
                fns[f"opt={lv} threads={th} spin={spin}"] = lambda s=s, feed=feed: s.run(None, feed)
    mp = h * w / 1e6
    st = _interleaved(fns, a.repeats)
    print(f"{name}: raw onnxruntime {ort.__version__} session, {h}x{w}, {a.repeats} interleaved repeats")
    for k, (wall, cpu) in st.items():
        print(f"  {k:32s} {1e3 * wall / mp:9.1f} ms/MP wall {1e3 * cpu / mp:9.1f} ms/MP cpu", flush=True)


_MEM_CHILD = r"""
import json, resource, sys, numpy as np
sys.path.insert(0, {bench!r})
from baselines_speed import _inputs
from confbench.methods import get_method
h, w, name, tile, threads = {h}, {w}, {name!r}, {tile!r}, {threads}
inp = _inputs(h, w)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
m = get_method(name, threads=threads, tile=tile)
m(inp)
print(json.dumps(dict(before_kb=base, peak_kb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)))
"""


def memory(a, h, w):
    bench = os.path.dirname(os.path.abspath(__file__))
    for name in (a.memory, a.memory + "-int8"):
        for tile in a.tiles.split(","):
            tile = None if tile == "none" else (tile if tile == "auto" else int(tile))
            code = _MEM_CHILD.format(bench=bench, h=h, w=w, name=name, tile=tile, threads=a.threads)
            r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
            if r.returncode:
                print(f"{name} tile={tile}: failed: {r.stderr.strip().splitlines()[-1:]}")
                continue
            d = json.loads(r.stdout.strip().splitlines()[-1])
            print(f"{name:9s} tile={str(tile):5s} {h}x{w} ({h * w / 1e6:.2f} MP): peak RSS "
                  f"{d['peak_kb'] / 1024:7.0f} MB (process before the call: {d['before_kb'] / 1024:.0f} MB)",
                  flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="375x1242", help="HxW")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--providers", default="cpu", help="cpu, cuda or onnxruntime provider names")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tile", type=int, default=None)
    ap.add_argument("--models", default="ccnn,lgc,otb")
    ap.add_argument("--audit", default=None, metavar="MODEL")
    ap.add_argument("--memory", default=None, metavar="MODEL")
    ap.add_argument("--tiles", default="auto,none", help="--memory: tile settings (auto, none, pixels)")
    a = ap.parse_args(argv)
    h, w = (int(v) for v in a.size.lower().split("x"))
    print(f"load avg at start: {os.getloadavg()[0]:.2f} (shared machine: wall times include waiting "
          "for a core; CPU times and interleaved ratios are steadier)", flush=True)
    if a.audit:
        audit(a, h, w)
    elif a.memory:
        memory(a, h, w)
    else:
        speed(a, h, w)
    print(f"load avg after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
