"""Time per megapixel of the ONNX baselines (fp32 and int8) against the host's arithmetic bound.

    python benchmarks/baselines_speed.py [--size 375x1242] [--threads 1,2] [--repeats 2]
    python benchmarks/baselines_speed.py --models ccnn,otb --threads 2
    python benchmarks/baselines_speed.py --audit ccnn        # optimisation levels x threads x spinning
    python benchmarks/baselines_speed.py --memory lgc --size 1000x1000   # peak RSS, auto / untiled

Default: each fp32 model and its int8 variant (``NAME-int8``, made by ``baselines/quantize.py``)
run **interleaved** (one call of each per repeat, after a warm-up call on a 64x96 frame) through
the confbench method (so padding, tiling and the session factory ``confbench/models/sessions.py``
are included), at each thread count. Printed:

* the host: date, CPU model, LLVM cpu, ISA, clocks (``benchmarks/host.py``), the measured per-core
  peaks in GMAC/s (fp32: ``vfmadd231ps`` chains; int8: ``vpdpbusd`` with VNNI, else
  ``vpmaddubsw``+``vpmaddwd``+``vpaddd``), and the cores available to this process;
* per int8 model: which counted nodes onnxruntime runs as integer kernels (its optimised graph,
  ``confbench/models/ort_precision.py``);
* per model and thread count: MACs per frame pixel (``confbench/models/flops.py``, of the padded
  window the method runs), median wall and process CPU time (``time.process_time``, all threads)
  in ms/MP, achieved GMAC/s, the peak for its precision mix x threads, the bound (fp32 MACs /
  fp32 peak + int8 MACs / int8 peak, in ms/MP) and wall / bound, CPU / one-core bound;
* per fp32 model at 1 thread (skip with ``--no-profile``): onnxruntime's profiler's kernel times
  grouped by node kind (``confbench/models/ort_profile.py``: e.g. ``Conv 3x3``, ``Conv 1x1, Cout <= 4``,
  ``Concat``, the NCHWc ``Reorder*`` nodes), each with its MACs per pixel, achieved GMAC/s and its
  time over its MACs at the fp32 peak;
* targets: fp32 within 2x of its bound; int8 faster than fp32 (median wall), each MET / NOT met
  with the numbers; per fp32 model, what its MAC-counted kernels alone take over the bound (if
  that exceeds 2, the target is out of reach of those kernels whatever else is done). Input: random disparities (5-60 px, 5 % NaN) and a random RGB image.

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


def _interleaved(fns, repeats, warm=None):
    """{name: (median wall s, median process CPU s)} of calling each fn in turn ``repeats``
    times, after one warm-up call each (``warm``: {name: fn} to warm up with instead, e.g. the
    same model on a small frame: session creation and weight prepacking)."""
    res = {k: ([], []) for k in fns}
    for f in (warm or fns).values():
        f()
    for _ in range(repeats):
        for k, f in fns.items():
            c0, t0 = time.process_time(), time.perf_counter()
            f()
            res[k][0].append(time.perf_counter() - t0)
            res[k][1].append(time.process_time() - c0)
    return {k: (statistics.median(w), statistics.median(c)) for k, (w, c) in res.items()}


def window_shape(name, h, w):
    """(H, W) of the window the confbench method feeds its graph for an h x w frame (rounded up
    to the spec's multiple, plus the pad on each side), and whether ``tile="auto"`` tiles it."""
    from confbench.methods import onnx_models as om

    base = name.replace("-int8", "")
    spec = om._spec(base, om.default_model_path(name))
    m, p = max(1, int(spec["multiple"])), int(spec["pad"])
    hm, wm = -(-h // m) * m, -(-w // m) * m
    tiled = bool(om.windows((h, w), spec, "auto"))
    return (hm + 2 * p, wm + 2 * p), tiled


def host_peaks(repeats=200):
    """Measured per-core peaks of this host (benchmarks/host.py): {"fp32": (GMAC/s, how),
    "int8": (GMAC/s, how)}, the widest vector width the host has (and the best of the widths
    measured), plus the clocks {width: GHz} and the LLVM cpu / feature list."""
    import host

    cpu, feats = host.host_cpu()
    feats = set(feats)
    widths = [b for b, f in ((256, "avx2"), (512, "avx512f")) if f in feats]
    vnni = {512: "avx512vnni" in feats,
            256: "avxvnni" in feats or {"avx512vnni", "avx512vl"} <= feats}
    fp = {b: host.fp32_peak(b, repeats=repeats)[0] for b in widths}
    i8 = {b: (host.int8_peak(b, vnni[b], repeats=repeats)[0],
              "vpdpbusd" if vnni[b] else "vpmaddubsw+vpmaddwd+vpaddd")
          for b in widths if b == 256 or "avx512bw" in feats}
    bf = max(fp, key=fp.get)
    bi = max(i8, key=lambda b: i8[b][0])
    return {
        "fp32": (fp[bf], f"vfmadd231ps {bf}-bit (" + ", ".join(f"{b}-bit {g:.1f}" for b, g in fp.items()) + ")"),
        "int8": (i8[bi][0], f"{i8[bi][1]} {bi}-bit (" + ", ".join(f"{b}-bit {g[0]:.1f}" for b, g in i8.items()) + ")"),
        "cpu": cpu, "feats": feats, "amx": sorted(f for f in feats if f.startswith("amx")),
    }


def print_host(peaks, ghz, cores):
    from confbench.timing import cpu_model
    import onnxruntime as ort

    vec = sorted(f for f in peaks["feats"] if f.startswith(("avx", "fma", "amx", "sse4")))
    print(f"host: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {cpu_model()}; LLVM cpu {peaks['cpu']}; "
          f"{os.cpu_count()} cpus; onnxruntime {ort.__version__}")
    print(f"  ISA: {' '.join(vec)}")
    print("  clock (dependent-add chains): " + ", ".join(
        f"{'scalar' if b == 0 else f'{b}-bit'} {g:.2f} GHz" for b, g in ghz.items()))
    print(f"  peak per core, GMAC/s: fp32 {peaks['fp32'][0]:.1f} [{peaks['fp32'][1]}]; "
          f"int8 {peaks['int8'][0]:.1f} [{peaks['int8'][1]}]"
          + (f"; AMX {'/'.join(peaks['amx'])} present, not measured (the int8 bound ignores it)" if peaks["amx"] else ""))
    print(f"  cores available (2 concurrent spin loops / 1): {cores:.2f}", flush=True)


def speed(a, h, w):
    """Per model, precision and thread count: MACs/px, ms/MP (median wall and CPU), achieved
    GMAC/s, the host's peak for that precision x threads, time / bound; then the targets."""
    import host

    from confbench.methods import get_method
    from confbench.methods import onnx_models as om
    from confbench.models.flops import count_macs
    from confbench.models.ort_precision import as_run, onnxruntime_int8_nodes

    ghz = host.measure_ghz(100)
    peaks = host_peaks()
    print_host(peaks, ghz, host.available_cores(2))
    inp, small = _inputs(h, w), _inputs(64, 96)
    mp = h * w / 1e6
    threads = [int(t) for t in str(a.threads).split(",")]
    rows = []
    print(f"\n{h}x{w} frame ({mp:.3f} MP), {a.repeats} interleaved repeats after a warm-up on 64x96; ms/MP of the frame; "
          "bound = fp32 MACs / fp32 peak + int8 MACs / int8 peak, peak per core x threads")
    print(f"  {'model':10s} {'thr':>3s} {'MAC/px':>8s} {'fp32 %':>6s} {'wall':>9s} {'cpu':>9s} {'GMAC/s':>7s} "
          f"{'peak':>6s} {'bound':>8s} {'wall/bd':>7s} {'cpu/bd1':>7s}")
    for name in a.models.split(","):
        names = [name] + ([f"{name}-int8"] if om.default_model_path(f"{name}-int8").is_file() else [])
        macs = {}
        for n in names:
            (wh, ww), tiled = window_shape(n, h, w)
            if tiled and a.tile is None:
                print(f"  note: {n} tiles a {h}x{w} frame (tile='auto'); MACs counted for one untiled window")
            c = count_macs(om.default_model_path(n), wh, ww)
            if n.endswith("-int8"):  # the precision each node runs at in onnxruntime, not the graph's format
                run = as_run(c, onnxruntime_int8_nodes(om.default_model_path(n)))
                fp_nodes = sorted(f"{x.name} ({x.op})" for x in run.nodes if x.precision == "fp32")
                print(f"  {n}: onnxruntime runs {len(run.nodes) - len(fp_nodes)} of {len(run.nodes)} counted nodes as "
                      f"integer kernels; float: {', '.join(fp_nodes) or 'none'} "
                      f"({100 * run.by_precision.get('fp32', 0) / run.total:.1f} % of the MACs; graph format: "
                      f"{100 * c.by_precision.get('fp32', 0) / c.total:.1f} %)")
                c = run
            macs[n] = c.by_precision
        for th in threads:
            ms = {n: get_method(n, threads=th, providers=a.providers, tile=a.tile) for n in names}
            st = _interleaved({n: (lambda m=m: m(inp)) for n, m in ms.items()}, a.repeats,
                              warm={n: (lambda m=m: m(small)) for n, m in ms.items()})
            for n in names:
                wall, cpu = st[n]
                fp, i8 = macs[n].get("fp32", 0), macs[n].get("int8", 0)
                bound1 = fp / (peaks["fp32"][0] * 1e9) + i8 / (peaks["int8"][0] * 1e9)  # s, one core
                bound = bound1 / th
                peak = (fp + i8) / (bound * 1e9)  # the precision mix's peak GMAC/s on th cores
                r = dict(model=n, threads=th, wall=wall, cpu=cpu, bound=bound, bound1=bound1, peak_fp32=peaks["fp32"][0],
                         macs_px=(fp + i8) / (h * w))
                rows.append(r)
                print(f"  {n:10s} {th:3d} {(fp + i8) / (h * w):8.0f} {100 * fp / (fp + i8):6.1f} "
                      f"{1e3 * wall / mp:9.1f} {1e3 * cpu / mp:9.1f} {(fp + i8) / wall / 1e9:7.1f} {peak:6.1f} "
                      f"{1e3 * bound / mp:8.1f} {wall / bound:7.2f} {cpu / bound1:7.2f}", flush=True)
    print("  (MAC/px: per frame pixel, of the padded window the method runs; fp32 %: share of MACs that "
          "onnxruntime runs in float32 kernels; wall, cpu, bound: ms/MP; wall/bd: median wall over the bound on thr cores; "
          "cpu/bd1: median process CPU time over the one-core bound, steadier on a shared machine)")
    prof = {} if a.no_profile else node_profiles(a, h, w, peaks)
    targets(rows, mp, prof)
    return rows


def model_feeds(name, h, w):
    """The feed dict the confbench method gives its graph for the benchmark's h x w frame (one
    untiled window: padded to the spec's multiple, plus its pad)."""
    from confbench.methods import onnx_models as om
    from confbench.models.sessions import get_session

    spec = om._spec(name.replace("-int8", ""), om.default_model_path(name))
    x = om._prepare(_inputs(h, w), spec, name)
    (wh, ww), _ = window_shape(name, h, w)
    p = int(spec["pad"])
    x = np.pad(x, ((0, 0), (p, wh - h - p), (p, ww - w - p)))
    return om._split_planes(x, spec, get_session(om.default_model_path(name), 1))


def node_profiles(a, h, w, peaks):
    """Per fp32 model, one thread: onnxruntime's per-node kernel times grouped by kind
    (``confbench/models/ort_profile.py``), printed with each kind's MACs, achieved GMAC/s and its
    time over its MACs at the fp32 peak. Returns {model: :func:`~confbench.models.ort_profile.by_kind` of
    its kernels}."""
    from confbench.methods import onnx_models as om
    from confbench.models.ort_profile import by_kind, profile_nodes

    mp = h * w / 1e6
    pk = peaks["fp32"][0]
    print(f"\nper node kind, fp32, 1 thread, one untiled window, one profiled run after a warm-up whose memory it "
          f"reuses (no page faults); onnxruntime's profiler's wall time per kernel x the run's CPU / wall (the share "
          f"of the run this process had a core for), in ms/MP of the frame; x peak = that time over the kind's MACs "
          f"at {pk:.1f} GMAC/s")
    out = {}
    for name in a.models.split(","):
        nodes, run_s, cpu_s = profile_nodes(om.default_model_path(name), model_feeds(name, h, w), threads=1)
        share = min(1.0, cpu_s / run_s)
        for n in nodes:
            n.seconds *= share
        kinds = out[name] = by_kind(nodes)
        tot = sum(v[0] for v in kinds.values())
        print(f"  {name}: run {1e3 * run_s / mp:.0f} ms/MP wall, {1e3 * cpu_s / mp:.0f} CPU (x {share:.2f}), "
              f"kernels {1e3 * tot / mp:.0f}")
        for k, (sec, macs, cnt) in kinds.items():
            g = f"{macs / sec / 1e9:7.1f} {sec / (macs / (pk * 1e9)):6.2f}" if macs else f"{'':7s} {'':6s}"
            print(f"    {k:26s} {cnt:3d} nodes {1e3 * sec / mp:8.0f} ms/MP {100 * sec / tot:5.1f} %  "
                  f"{macs / (h * w):9.0f} MAC/px {g}", flush=True)
    print("  (columns: nodes, time, share of the kernels' time, MACs per frame pixel, achieved GMAC/s, x peak)")
    return out


def targets(rows, mp, prof=None):
    """fp32 within 2x of its bound; int8 faster than fp32 (median wall, per thread count). With
    ``prof`` (:func:`node_profiles`): whether onnxruntime's convolution kernels alone allow 2x."""
    print("\ntargets:")
    by = {(r["model"], r["threads"]): r for r in rows}
    pk = rows[0]["peak_fp32"] if rows else float("nan")
    for (n, th), r in by.items():
        if n.endswith("-int8"):
            continue
        ok = r["wall"] <= 2 * r["bound"]
        print(f"  fp32 {n} within 2x of peak, {th} thread(s): wall {1e3 * r['wall'] / mp:.1f} ms/MP = "
              f"{r['wall'] / r['bound']:.2f}x the bound {1e3 * r['bound'] / mp:.1f} (cpu {r['cpu'] / r['bound1']:.2f}x): "
              + ("MET" if ok else "NOT met"))
    for n, kinds in (prof or {}).items():
        counted = {k: v for k, v in kinds.items() if v[1]}
        sec, macs = sum(v[0] for v in counted.values()), sum(v[1] for v in counted.values())
        best = max(counted, key=lambda k: counted[k][1] / counted[k][0])
        big = max(counted, key=lambda k: counted[k][1])
        r = by.get((n, 1))
        floor = sec / (r["bound1"]) if r else float("nan")
        rate = {k: v[1] / v[0] / 1e9 for k, v in counted.items()}
        kinds_s = f"the bulk ({big}, {100 * counted[big][1] / macs:.0f} % of the MACs) at {rate[big]:.1f} GMAC/s" + (
            "" if best == big else f", the fastest kind ({best}) at {rate[best]:.1f}")
        print(f"    {n} (profile, 1 thread): its MAC-counted nodes alone take {floor:.2f}x the one-core bound "
              f"({macs / sec / 1e9:.1f} GMAC/s of {pk:.1f}); {kinds_s}: "
              + ("2x is out of reach of these onnxruntime kernels on this host even if every other node took no time"
                 if floor > 2 else "these kernels alone would allow 2x"))
    for (n, th), r in by.items():
        if not n.endswith("-int8") or (n[:-5], th) not in by:
            continue
        f = by[(n[:-5], th)]
        ok = r["wall"] < f["wall"]
        line = (f"  {n} faster than fp32, {th} thread(s): wall {1e3 * r['wall'] / mp:.1f} vs "
                f"{1e3 * f['wall'] / mp:.1f} ms/MP ({f['wall'] / r['wall']:.2f}x; cpu {f['cpu'] / r['cpu']:.2f}x): "
                + ("MET" if ok else "NOT met"))
        line += (f"; bounds {1e3 * r['bound'] / mp:.1f} vs {1e3 * f['bound'] / mp:.1f} ms/MP (fp32 bound / int8 bound "
                 f"{f['bound'] / r['bound']:.2f}x; the speed-up exceeds it where fp32 runs further from its bound)")
        print(line)
    print("  AUC band of the int8 variants (within 1 % relative of fp32): not measured here; "
          "tests/test_quantized.py and baselines/README.md")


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
    ap.add_argument("--threads", default="1,2", help="thread counts, e.g. 1,2 (--audit/--memory: the first)")
    ap.add_argument("--providers", default="cpu", help="cpu, cuda or onnxruntime provider names")
    ap.add_argument("--repeats", type=int, default=2, help="timed calls per setting (median; default 2: ~3 min)")
    ap.add_argument("--tile", type=int, default=None)
    ap.add_argument("--models", default="ccnn,lgc,otb")
    ap.add_argument("--no-profile", action="store_true", help="skip the per-node-kind profile (fp32, 1 thread)")
    ap.add_argument("--audit", default=None, metavar="MODEL")
    ap.add_argument("--memory", default=None, metavar="MODEL")
    ap.add_argument("--tiles", default="auto,none", help="--memory: tile settings (auto, none, pixels)")
    import host

    host.allocator_arg(ap)
    a = ap.parse_args(argv)
    h, w = (int(v) for v in a.size.lower().split("x"))
    print(f"at start: {host.uptime()} (shared machine: wall times include waiting "
          "for a core; CPU times and interleaved ratios are steadier)", flush=True)
    print(host.use_allocator(a.allocator), flush=True)
    if a.audit or a.memory:
        a.threads = int(str(a.threads).split(",")[0])
    if a.audit:
        audit(a, h, w)
    elif a.memory:
        memory(a, h, w)
    else:
        speed(a, h, w)
    print(f"at end: {host.uptime()}; cores available (2 concurrent spin loops / 1): {host.available_cores(2):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
