"""Speed of DDCV (both variants): ms per megapixel, against baselines run in the same process.

    python benchmarks/ddcv_speed.py            # 375×1242 and 1000×1000, 15 interleaved repeats
    python benchmarks/ddcv_speed.py --quick    # 5 repeats, 375×1242, NumPy reference once
    python benchmarks/ddcv_speed.py --sizes 375x1242 --repeats 31

Inputs are synthetic but realistic (a smooth random prior, a disparity that follows it with
noise, outliers and 5 % invalid pixels). Every kernel is warmed up (JIT / cache load) first.

Printed, per size:

* ``ddcv`` (explicit-SIMD kernels, the default ``backend="numba"``) and ``ddcv auto`` (the
  previous auto-vectorised numba kernels, ``backend="numba-auto"``), **interleaved** (one call
  of each per repeat, so that load changes hit both alike): median and minimum wall time, the
  median process CPU time (``time.process_time``: all threads; on a loaded machine the wall
  time includes waiting for a core, the CPU time does not), and the ratio;
* ``ddcv-ref`` without and with the left-right step (a right disparity given), interleaved,
  and their ratio;
* the NumPy reference (bitwise equal, checked) and the speed-up over it;
* the per-stage profile of the SIMD pipeline (wall and CPU, ms/MP), the vector ISA that each
  compiled kernel uses (registers counted in its assembly: zmm = 512-bit AVX-512, ymm = 256-bit
  AVX2, xmm only = SSE), and the distance to the 9.13 ms/MP target (the paper's RTX 4090
  figure) with what remains where.
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import time

import numpy as np

TARGET_MS_PER_MP = 9.13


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


def isa_of(asm: str) -> str:
    """Vector ISA used by an assembly listing: the widest vector registers it names."""
    z = len(re.findall(r"%zmm\d+", asm))
    y = len(re.findall(r"%ymm\d+", asm))
    x = len(re.findall(r"%xmm\d+", asm))
    k = len(re.findall(r"%k[1-7]\b", asm))
    if z:
        kind = "AVX-512 (512-bit zmm)"
    elif y:
        kind = "AVX2 (256-bit ymm)"
    elif x:
        kind = "SSE (128-bit xmm)"
    else:
        kind = "scalar"
    return f"{kind}; register mentions zmm {z}, ymm {y}, xmm {x}, mask k1-k7 {k}"


def numba_asm(fn) -> str:
    """Assembly of a numba kernel's compiled signatures. Kernels loaded from numba's disk cache
    cannot be inspected, so an uncached copy is compiled for the same signatures (seconds)."""
    import numba

    opts = {k: v for k, v in fn.targetoptions.items() if k in ("parallel", "nogil", "fastmath")}
    fresh = numba.njit(**opts)(fn.py_func)
    for sig in fn.signatures:
        fresh.compile(sig)
    return "\n".join(fresh.inspect_asm(sig) for sig in fresh.signatures)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="5 repeats, 375x1242, NumPy reference once")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--sizes", default=None, help="HxW,... (default 375x1242,1000x1000)")
    args = ap.parse_args(argv)

    import llvmlite
    import numba

    from confbench.methods.ddcv import ddcv_confidence, ddcv_ref_confidence
    from confbench.timing import cpu_model

    reps = args.repeats or (5 if args.quick else 15)
    sizes = args.sizes or ("375x1242" if args.quick else "375x1242,1000x1000")
    np_reps = 1 if args.quick else 3
    print(f"{cpu_model()}; numba {numba.__version__}, llvmlite {llvmlite.__version__}, threads used: "
          f"{numba.get_num_threads()}, cpus: {os.cpu_count()}, load avg at start: {os.getloadavg()[0]:.2f}")
    print("(shared machine: wall times include waiting for a core when others' jobs run; "
          "the CPU column and the interleaved ratios are the steadier figures)")
    first = None
    for size in sizes.split(","):
        H, W = (int(s) for s in size.lower().split("x"))
        D, R = make_inputs(H, W)
        DR = (D + np.random.default_rng(1).normal(scale=0.5, size=D.shape)).astype(np.float32)
        mp = H * W / 1e6
        ms = lambda s: 1e3 * s / mp
        fns = {
            "ddcv": lambda: ddcv_confidence(D, R),
            "ddcv auto": lambda: ddcv_confidence(D, R, backend="numba-auto"),
            "ddcv-ref": lambda: ddcv_ref_confidence(D, R),
            "ddcv-ref+LR": lambda: ddcv_ref_confidence(D, R, DR),
        }
        for f in fns.values():
            f()  # warm-up (JIT / cache load)
        a = fns["ddcv"]()
        b = ddcv_confidence(D, R, backend="numpy")
        assert np.array_equal(a, b) and np.array_equal(a, fns["ddcv auto"]()), "backends disagree"
        assert np.array_equal(fns["ddcv-ref+LR"](), ddcv_ref_confidence(D, R, DR, backend="numpy"))
        st = interleaved(fns, reps)
        npy = interleaved({"ddcv": lambda: ddcv_confidence(D, R, backend="numpy"),
                           "ddcv-ref": lambda: ddcv_ref_confidence(D, R, backend="numpy")}, np_reps)
        print(f"\n{size}: {reps} interleaved repeats, ms per megapixel")
        print(f"  {'variant':12s} {'median':>8s} {'min':>8s} {'cpu':>8s}   notes")
        for k, (med, mn, cpu) in st.items():
            note = ""
            if k == "ddcv":
                note = (f"{st['ddcv auto'][0] / med:.2f}x ddcv auto (median), "
                        f"{st['ddcv auto'][2] / cpu:.2f}x (cpu); NumPy ref {ms(npy['ddcv'][0]):.0f} ms/MP "
                        f"= {npy['ddcv'][0] / med:.0f}x")
            elif k == "ddcv-ref":
                note = f"NumPy ref {ms(npy['ddcv-ref'][0]):.0f} ms/MP = {npy['ddcv-ref'][0] / med:.0f}x"
            elif k == "ddcv-ref+LR":
                note = (f"left-right step: {med / st['ddcv-ref'][0]:.2f}x ddcv-ref without it (median), "
                        f"{cpu / st['ddcv-ref'][2]:.2f}x (cpu); target <= 1.30x")
            print(f"  {k:12s} {ms(med):8.2f} {ms(mn):8.2f} {ms(cpu):8.2f}   {note}")
        if first is None:
            first = (size, D, R, st)
    size, D, R, st = first
    profile(D, R, reps, size)
    med = 1e3 * st["ddcv"][0] / (D.size / 1e6)
    verdict = "REACHED" if med <= TARGET_MS_PER_MP else f"NOT reached ({med / TARGET_MS_PER_MP:.2f}x the target)"
    print(f"\ntarget: ddcv <= {TARGET_MS_PER_MP} ms/MP median at {size} on this machine: {verdict}")
    print(f"load avg after: {os.getloadavg()[0]:.2f}")


def profile(D, R, reps, size):
    """Per-stage wall / CPU time of the SIMD pipeline, the ISA of each kernel, what remains."""
    import numba

    from confbench.methods import ddcv_kernel as K
    from confbench.methods.ddcv import _nblocks, window_offsets

    f32 = np.float32
    H, W = D.shape
    mp = D.size / 1e6
    threads, nb = numba.get_num_threads(), _nblocks(H)
    odi, odj = window_offsets(5, 1, forward=True)
    offs = tuple(zip(odi.tolist(), odj.tolist()))
    Dp, Rp = K.simd_prep(D, R, False, 5, threads, nb)
    rR, rD = K.simd_gamma(Dp, Rp, H, offs, threads, nb)
    g = float(rR.sum() / rD.sum())
    th = (f32(g), f32(2 * g), f32(2), f32(1))
    buf, rows_per = K.simd_votes(Dp, Rp, H, offs, th, False, threads, nb)
    stages = {
        "prep (NaN-padded copies)": lambda: K.simd_prep(D, R, False, 5, threads, nb),
        "gamma sums + row sums": lambda: K.simd_gamma(Dp, Rp, H, offs, threads, nb),
        "votes (60 symmetric pairs)": lambda: K.simd_votes(Dp, Rp, H, offs, th, False, threads, nb),
        "merge + m + C": lambda: K.simd_merge(buf, rows_per, Dp, H, W, 5, 1, False, threads, nb),
    }
    for f in stages.values():
        f()
    st = interleaved(stages, reps)
    tot_cpu = sum(v[2] for v in st.values())
    print(f"\nper-stage profile of ddcv ({size}, {threads} threads, {reps} interleaved repeats), ms/MP:")
    print(f"  {'stage':28s} {'median':>8s} {'min':>8s} {'cpu':>8s} {'cpu share':>9s}")
    for k, (med, mn, cpu) in st.items():
        print(f"  {k:28s} {1e3 * med / mp:8.2f} {1e3 * mn / mp:8.2f} {1e3 * cpu / mp:8.2f} {100 * cpu / tot_cpu:8.0f}%")
    print(f"  {'sum of stages':28s} {1e3 * sum(v[0] for v in st.values()) / mp:8.2f} "
          f"{1e3 * sum(v[1] for v in st.values()) / mp:8.2f} {1e3 * tot_cpu / mp:8.2f}")
    print("vector ISA of the compiled kernels (from their assembly):")
    print(f"  host has AVX-512 F/BW/VL: {K.host_has_avx512()}")
    print(f"  gamma (LLVM IR, llvmlite): {isa_of(K.simd_kernel('gamma', offs)[1])}")
    print(f"  votes (LLVM IR, llvmlite): {isa_of(K.simd_kernel('votes', offs)[1])}")
    for name in ("prep_paper_padded_rows", "merge_votes_rows", "gamma_rows_pairs", "paper_conf_sym"):
        print(f"  {name} (numba): {isa_of(numba_asm(getattr(K, name)))}")
    cpu_ms = 1e3 * tot_cpu / mp
    print(f"what remains: the stages use {cpu_ms:.1f} ms of CPU per MP; {TARGET_MS_PER_MP} ms/MP on "
          f"{threads} cores allows {TARGET_MS_PER_MP * threads:.1f} ms of CPU per MP with perfect scaling, "
          f"so the work itself is {cpu_ms / (TARGET_MS_PER_MP * threads):.2f}x the budget; the rest of the "
          "gap between the wall median and CPU/threads is waiting for a core (load) and thread hand-offs.")


if __name__ == "__main__":
    main()
