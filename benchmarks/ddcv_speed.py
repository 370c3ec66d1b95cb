"""Speed of DDCV on every backend, side by side, against the host's arithmetic bound.

    python benchmarks/ddcv_speed.py                  # 375x1242, 1 and 2 threads, 9 repeats
    python benchmarks/ddcv_speed.py --repeats 15 --threads 1,2 --size 375x1242

Inputs: a seeded synthetic frame (a smooth random prior, a disparity that follows it with
noise, 5 % outliers, 5 % NaN; ``make_inputs``). Every backend is warmed up (JIT / cache load)
and checked bitwise against the NumPy reference before timing. Printed:

* host: CPU model, LLVM CPU name and vector features, the core clock measured with a scalar
  dependent-add chain (``measure_ghz``), /proc/loadavg (``os.getloadavg``) at start and end;
* the backend ``backend="numba"`` runs here for each kernel family (``dispatch.selected_backend``,
  ``variant="ddcv"`` and ``variant="ddcv-ref"``) and why;
* per thread count, interleaved (one call of each per repeat): median and min wall time and
  median process CPU time (all threads) in ms per megapixel, and the ISA each backend ran;
  the 2-thread scaling (median 1 thread / median N threads);
* the per-stage profile of each explicit-SIMD backend (prep, gamma, votes alone, votes + C), and
  of ddcv-ref on each of its backends (``stage_times``: prep, gamma, den, votes, merge, lr);
* the arithmetic bound of each explicit-SIMD kernel: vector instructions of its tile loop
  (counted in its assembly) per pixel, divided by the vector ports of that width on this
  core (``PORTS``, a model of the microarchitecture, printed) and the measured clock; the
  measured kernel time over the bound; whether each target can be met under the bound.
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import time
from collections import Counter
from pathlib import Path

import numpy as np

from host import PORTS, available_cores, concurrent_throughput, measure_ghz, uptime

TARGET_DDCV = 9.13   # ms/MP, the paper's RTX 4090 figure
TARGET_SCALING = 1.8
TARGET_REF = 15.0    # ms/MP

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


def interleaved(fns, repeats):
    """{name: (wall median, wall min, cpu median)} in seconds, calling the functions in turn."""
    res = {k: ([], []) for k in fns}
    for _ in range(repeats):
        for k, f in fns.items():
            c0, t0 = time.process_time(), time.perf_counter()
            f()
            res[k][0].append(time.perf_counter() - t0)
            res[k][1].append(time.process_time() - c0)
    return {k: (statistics.median(w), min(w), statistics.median(c)) for k, (w, c) in res.items()}


def tile_loop_ops(asm: str, loops: int = 1):
    """Instructions per tile of the kernel's ``loops`` largest basic blocks (its tile loop;
    with 3, also the fused vote kernel's per-tile finalising loops, which follow in size) by
    class: vector ALU (names a zmm/ymm/xmm/k register and is not a plain vector load/store),
    vector loads and stores, scalar (general-purpose) instructions."""
    blocks = [b for b in re.split(r"\n(?=\.LBB\d+_\d+:)", asm) if b.startswith(".LBB")]
    blocks.sort(key=lambda b: -b.count("\n"))
    c = Counter()
    for line in "\n".join(b.split("\n", 1)[-1] for b in blocks[:loops]).split("\n"):
        ins = line.strip()
        if not ins or ins.startswith(("#", ".")):
            continue
        op = ins.split()[0]
        vec = re.search(r"%[xyz]mm\d+|%k[0-7]\b", ins)
        mem = "(" in ins
        if vec and op.startswith(("vmovup", "vmovap", "vmovdq", "vbroadcast")) and mem:
            c["vector store" if ins.rstrip().endswith(")") else "vector load"] += 1
        elif vec:
            c["vector ALU"] += 1
            c["of which with a memory operand"] += mem
        else:
            c["scalar"] += 1
    return c


def isa_of_asm(asm: str) -> str:
    z, y = len(re.findall(r"%zmm\d+", asm)), len(re.findall(r"%ymm\d+", asm))
    k = len(re.findall(r"%k[1-7]\b", asm))
    kind = "zmm (512-bit)" if z else "ymm (256-bit)" if y else "xmm/scalar"
    return f"{kind}; zmm {z}, ymm {y}, mask-register mentions {k}"


def _table(title, rows):
    print(f"\n{title}")
    print(f"  {'variant':11s} {'backend':12s} {'thr':>3s} {'median':>8s} {'min':>8s} {'cpu':>8s}   ISA")
    for r in rows:
        print(f"  {r[0]:11s} {r[1]:12s} {r[2]:3d} {r[3]:8.2f} {r[4]:8.2f} {r[5]:8.2f}   {r[6]}")


def host_header(ghz):
    import llvmlite
    import numba

    from confbench.methods.ddcv import jit
    from confbench.timing import cpu_model

    cpu, feats = jit.host_cpu()
    vec = [f for f in feats if f.startswith(("avx", "sse4", "fma", "neon", "sve"))]
    print(f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {cpu_model()}; LLVM cpu {cpu}; "
          f"{os.cpu_count()} cpus; numba {numba.__version__}, llvmlite {llvmlite.__version__}")
    print(f"vector features: {' '.join(vec)}")
    print("core clock (dependent-add chains, best of 300 short runs): " + ", ".join(
        f"{'scalar' if w == 0 else f'{w}-bit vpaddd'} {g:.2f} GHz" for w, g in ghz.items()) + f"; at start: {uptime()}")
    print(f"cores available to this process at start (2 concurrent spin loops / 1): {available_cores(2):.2f}")
    return cpu


def time_backends(D, R, DR, nthreads, reps, backends):
    """Interleaved timing of every backend of ddcv, ddcv-ref and ddcv-ref + left-right step."""
    import numba

    from confbench.methods.ddcv.paper import ddcv_confidence
    from confbench.methods.ddcv.refvariant import ddcv_ref_confidence

    numba.set_num_threads(nthreads)
    fns = {("ddcv", b): (lambda b=b: ddcv_confidence(D, R, backend=b)) for b in backends}
    for b in backends:
        fns[("ddcv-ref", b)] = lambda b=b: ddcv_ref_confidence(D, R, backend=b)
        fns[("ddcv-ref+LR", b)] = lambda b=b: ddcv_ref_confidence(D, R, DR, backend=b)
    for f in fns.values():
        f()
    return interleaved(fns, reps)


def stage_profile(D, R, isa, nthreads, reps):
    """{stage: (median, min, cpu)} seconds of the explicit-SIMD pipeline's passes: prep, gamma,
    votes alone (the unfused kernel, for its bound) and votes+C (the fused kernel the pipeline
    runs: votes, in-kernel C, the merge of each block's first rows)."""
    from confbench.methods.ddcv import runtime
    from confbench.methods.ddcv.params import gamma_from_sums, paper_spec

    s = paper_spec()
    H, W = D.shape
    nb = runtime.nblocks(H, nthreads)
    Dp, Rp = runtime.simd_prep(D, R, False, s.reach, isa, nthreads, nb)
    rR, rD = runtime.simd_gamma(Dp, Rp, H, s.forward_pairs(True), isa, nthreads, nb)
    th = s.thresholds(gamma_from_sums(float(rR.sum()), float(rD.sum())))
    st = {
        "prep": lambda: runtime.simd_prep(D, R, False, s.reach, isa, nthreads, nb),
        "gamma": lambda: runtime.simd_gamma(Dp, Rp, H, s.forward_pairs(True), isa, nthreads, nb),
        "votes": lambda: runtime.simd_votes(Dp, Rp, H, s.forward_pairs(), th, False, isa, nthreads, nb),
        "votes+C": lambda: runtime.simd_votes_fused(Dp, Rp, H, W, s, th, isa, nthreads, nb),
    }
    for f in st.values():
        f()
    return interleaved(st, reps)


def kernel_bound(isa, cpu, ghz):
    """{kernel: (vector ALU ops / px, loads / px, ports, bound ms/MP on one core)}."""
    from confbench.methods.ddcv import jit
    from confbench.methods.ddcv.params import paper_spec

    s = paper_spec()
    ports = PORTS.get(cpu, {}).get(isa.bits)
    out = {}
    for kind in ("gamma", "votes", "votes+C"):
        k = jit.kernel("votes-fused" if kind == "votes+C" else kind, s.forward_pairs(kind == "gamma"), isa)
        c = tile_loop_ops(k.asm, 3 if kind == "votes+C" else 1)
        alu, ld = c["vector ALU"] / isa.lanes, (c["vector load"] + c["of which with a memory operand"]) / isa.lanes
        cyc = max(alu / (ports or 2), ld / 2)
        out[kind] = (alu, ld, ports, cyc / ghz[isa.bits], c)
    return out


def ref_stage_profile(D, R, DR, backend, nthreads, reps):
    """{stage: (median, min)} seconds of ddcv-ref + left-right step on ``backend`` per stage
    (``ddcv_ref_confidence(stage_times=...)``), over ``reps`` runs after a warm-up."""
    import numba

    from confbench.methods.ddcv.refvariant import ddcv_ref_confidence

    numba.set_num_threads(nthreads)
    ddcv_ref_confidence(D, R, DR, backend=backend)
    runs = []
    for _ in range(reps):
        st = {}
        ddcv_ref_confidence(D, R, DR, backend=backend, stage_times=st)
        runs.append(st)
    return {k: (statistics.median(r[k] for r in runs), min(r[k] for r in runs)) for k in runs[0]}


def ref_kernel_bound(isa, cpu, ghz):
    """(vector ALU ops / px, ports, bound ms/MP on one core, tile-loop counts) of ddcv-ref's
    against-vote kernels for ``isa`` at the defaults (84 pairs on column-permuted maps; the
    tile loops of every kernel the pairs are split into, summed)."""
    from confbench.methods.ddcv import irgen_ref, jit
    from confbench.methods.ddcv.params import ref_weights_int

    odi, odj, wq, _ = ref_weights_int(6, 4, "gaussian", 10.0)
    pairs = tuple((int(a), int(b) // 4, int(w)) for a, b, w in zip(odi, odj, wq))
    c = Counter()  # summed over the kernels the pairs are split into (irgen_ref.ref_vote_groups)
    for g in irgen_ref.ref_vote_groups(pairs, isa):
        c += tile_loop_ops(jit.kernel("ref-votes", g, isa).asm)
    ports = PORTS.get(cpu, {}).get(isa.bits)
    alu = c["vector ALU"] / isa.lanes
    return alu, ports, alu / (ports or 2) / ghz[isa.bits], c


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--threads", default="1,2", help="thread counts, e.g. 1,2")
    ap.add_argument("--size", default="375x1242", help="HxW")
    args = ap.parse_args(argv)

    from confbench.methods.ddcv import dispatch
    from confbench.methods.ddcv.paper import ddcv_confidence
    from confbench.methods.ddcv.refvariant import ddcv_ref_confidence

    ghz = measure_ghz()
    cpu = host_header(ghz)
    choice = dispatch.selected_backend()
    rc = dispatch.selected_backend(variant="ddcv-ref")
    ref_choice = rc.backend
    for v, c in (("ddcv", choice), ("ddcv-ref", rc)):
        print(f"dispatch {v} (backend='numba'): {c.backend} [{c.isa}], {c.how}"
              f"{f' (cached as {Path(c.cache).name})' if c.cache else ''}; measured ms/MP {c.ms_per_mp}")
    H, W = (int(x) for x in args.size.lower().split("x"))
    D, R = make_inputs(H, W)
    DR = (D + np.random.default_rng(1).normal(scale=0.5, size=D.shape)).astype(np.float32)
    mp = D.size / 1e6
    ms = lambda s: 1e3 * s / mp
    backends = dispatch.candidates()
    ref = ddcv_confidence(D, R, backend="numpy")
    for b in backends:
        assert np.array_equal(ddcv_confidence(D, R, backend=b), ref), f"{b} differs from numpy"
    ref_lr = ddcv_ref_confidence(D, R, DR, backend="numpy")
    for b in backends:
        assert np.array_equal(ddcv_ref_confidence(D, R, DR, backend=b), ref_lr), f"ddcv-ref {b} differs"
    print(f"bitwise equal to the NumPy reference at {args.size}: ddcv and ddcv-ref (+ left-right step) "
          f"on {', '.join(backends)}")
    npy = interleaved({"ddcv": lambda: ddcv_confidence(D, R, backend="numpy"),
                       "ddcv-ref": lambda: ddcv_ref_confidence(D, R, backend="numpy")}, 1)
    threads = [int(t) for t in args.threads.split(",")]
    res = {n: time_backends(D, R, DR, n, args.repeats, backends) for n in threads}
    rows = []
    for n in threads:
        for (v, b), (med, mn, cpu_s) in res[n].items():
            isa = dispatch.isa_of(b)
            mark = " *" if b == (choice.backend if v == "ddcv" else ref_choice) else ""  # per family
            rows.append((v, b + mark, n, ms(med), ms(mn), ms(cpu_s), isa))
    for v, key in (("ddcv", "ddcv"), ("ddcv-ref", "ddcv-ref")):
        rows.append((v, "numpy", 1, ms(npy[key][0]), ms(npy[key][1]), ms(npy[key][2]), "NumPy reference"))
    _table(f"{args.size}, {args.repeats} interleaved repeats, ms per megapixel (* = dispatch's choice)", rows)
    if len(threads) > 1:
        n0, n1 = threads[0], threads[-1]
        print(f"\nscaling {n0} -> {n1} threads (median wall): " + ", ".join(
            f"{v}[{b}] {res[n0][(v, b)][0] / res[n1][(v, b)][0]:.2f}x" for (v, b) in res[n0]))
    report_bounds(D, R, DR, cpu, ghz, threads, args.repeats, res, choice, ref_choice, ms)
    print(f"\nat end: {uptime()}; cores available (2 concurrent spin loops / 1): {available_cores(2):.2f}")


def report_bounds(D, R, DR, cpu, ghz, threads, reps, res, choice, ref_choice, ms):
    from confbench.methods.ddcv import dispatch

    nmax = threads[-1]
    bounds = {}
    for b, isa in dispatch.SIMD_ISA.items():
        if b not in dispatch.candidates():
            continue
        kb = kernel_bound(isa, cpu, ghz)
        bounds[b] = kb
        ports = kb["gamma"][2]
        print(f"\n{b} [{isa.describe()}]: arithmetic bound, {ports or 'UNKNOWN (assumed 2)'} vector ports "
              f"of {isa.bits} bits ({cpu}), {ghz[isa.bits]:.2f} GHz ({isa.bits}-bit chain)")
        for n in threads:
            st = stage_profile(D, R, isa, n, reps)
            kb.setdefault("prep min", {})[n] = ms(st["prep"][1])
            print(f"  {n} thread(s), stage median / min / cpu ms/MP: " + "; ".join(
                f"{k} {ms(v[0]):.2f} / {ms(v[1]):.2f} / {ms(v[2]):.2f}" for k, v in st.items()))
            for kind in ("gamma", "votes", "votes+C"):
                alu, ld, _, one, c = kb[kind]
                print(f"    {kind}: {alu:.1f} vector ALU ops/px, {ld:.1f} vector loads/px "
                      f"(tile loop: {dict(c)}) -> bound {one / n:.2f} ms/MP on {n} core(s); "
                      f"measured median {ms(st[kind][0]):.2f} = {ms(st[kind][0]) / (one / n):.2f}x the bound")
        tot = (kb["gamma"][3] + kb["votes+C"][3]) / nmax
        med = ms(res[nmax][("ddcv", b)][0])
        print(f"  whole ddcv on {nmax} cores: bound of gamma + votes+C {tot:.2f} ms/MP (the prep pass and the "
              f"numba merge of each block's first rows excluded); measured median {med:.2f} = {med / tot:.2f}x that bound")
    ref_bounds, ref_prof = {}, {}
    print("\nddcv-ref + left-right step per stage, median / min ms/MP (stage_times; '*' = the ddcv-ref dispatch's choice):")
    for b in dispatch.candidates():
        ref_prof[b] = {}
        for n in threads:
            st = ref_prof[b][n] = ref_stage_profile(D, R, DR, b, n, reps)
            print(f"  {b}{' *' if b == ref_choice else ''}, {n} thread(s): " + "; ".join(
                f"{k} {ms(v[0]):.2f} / {ms(v[1]):.2f}" for k, v in st.items()))
    for b, isa in dispatch.SIMD_ISA.items():
        if b not in dispatch.candidates():
            continue
        alu, ports, one, c = ref_bounds[b] = ref_kernel_bound(isa, cpu, ghz)
        print(f"ddcv-ref against-vote kernel ({b}, {isa.describe()}, 84 pairs on column-permuted maps): {alu:.1f} "
              f"vector ALU ops/px (tile loop: {dict(c)}) / {ports or 'UNKNOWN (assumed 2)'} ports of {isa.bits} bits "
              f"/ {ghz[isa.bits]:.2f} GHz -> bound {one:.2f} ms/MP on 1 core; " + "; ".join(
                  f"{n} thread(s): bound {one / n:.2f}, measured median {ms(ref_prof[b][n]['votes'][0]):.2f} = "
                  f"{ms(ref_prof[b][n]['votes'][0]) / (one / n):.2f}x" for n in threads))
    print("\ntargets:")
    b = choice.backend
    med = ms(res[nmax][("ddcv", b)][0])
    line = f"  ddcv <= {TARGET_DDCV} ms/MP median, {nmax} threads: measured {med:.2f} ({b}): "
    if b in bounds:
        tot = (bounds[b]["gamma"][3] + bounds[b]["votes+C"][3]) / nmax
        floor = tot + bounds[b]["prep min"][nmax]
        line += ("MET" if med <= TARGET_DDCV else
                 f"NOT met; the arithmetic bound of gamma + votes+C alone is {tot:.2f} ms/MP = "
                 f"{tot / TARGET_DDCV:.2f}x the target; with the prep pass (measured min "
                 f"{bounds[b]['prep min'][nmax]:.2f} ms/MP) {floor:.2f} ms/MP = {floor / TARGET_DDCV:.2f}x"
                 + (" (not reachable on this host with these kernels)" if floor > TARGET_DDCV else ""))
    else:
        line += "MET" if med <= TARGET_DDCV else "NOT met (no bound computed for a numba backend)"
    print(line)
    if len(threads) > 1:
        sc = res[threads[0]][("ddcv", b)][0] / res[nmax][("ddcv", b)][0]
        cores = available_cores(nmax)
        from confbench.methods.ddcv.paper import ddcv_confidence

        def one_thread_frame():
            import numba
            was = numba.get_num_threads()
            numba.set_num_threads(1)  # numba's setting is per thread
            try:
                ddcv_confidence(D, R, backend=b)
            finally:
                numba.set_num_threads(was)
        ceil = concurrent_throughput(one_thread_frame, nmax, repeats=max(3, reps // 2))
        print(f"  scaling {threads[0]}->{nmax} threads >= {TARGET_SCALING}x ({b}): {sc:.2f}x: "
              f"{'MET' if sc >= TARGET_SCALING else 'NOT met'}; {nmax} concurrent spin loops get {cores:.2f}x "
              f"one now" + (" (other processes' load leaves less than the target)" if cores < TARGET_SCALING else "")
              + f"; {nmax} whole frames at once, one thread each, get {ceil:.2f}x one frame's throughput (the "
              f"ceiling of any split of a frame on this host now)"
              + (": the target is above it" if ceil < TARGET_SCALING else ""))
    rm = ms(res[nmax][("ddcv-ref", ref_choice)][0])
    line = f"  ddcv-ref <= {TARGET_REF} ms/MP median, {nmax} threads: measured {rm:.2f} ({ref_choice}): "
    line += "MET" if rm <= TARGET_REF else "NOT met"
    if ref_bounds:
        best = min(ref_bounds, key=lambda b: ref_bounds[b][2])
        rb = ref_bounds[best][2] / nmax
        prep = ref_prof[best][nmax]
        rest = sum(prep[k][1] for k in ("prep", "gamma", "den", "merge"))
        line += (f"; the lowest arithmetic bound of its against-vote kernel alone is {rb:.2f} ms/MP on {nmax} "
                 f"cores ({best}) = {rb / TARGET_REF:.2f}x the target; with the other stages' measured min "
                 f"({ms(rest):.2f} ms/MP: prep, gamma, den, merge) {rb + ms(rest):.2f} ms/MP = "
                 f"{(rb + ms(rest)) / TARGET_REF:.2f}x"
                 + (" (not reachable on this host with these kernels)" if rb + ms(rest) > TARGET_REF else ""))
    print(line)


if __name__ == "__main__":
    main()
