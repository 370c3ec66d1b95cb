"""The host's clocks and arithmetic peaks, measured with llvmlite inline-assembly loops.

Shared by the benchmarks (``ddcv_speed.py``, ``baselines_speed.py``); one implementation each:

* :func:`asm_loop` / :func:`spin_kernel`: a JIT-compiled loop of given instructions (ctypes,
  releases the GIL);
* :func:`available_cores`: how many cores this process gets now (concurrent spin loops / one);
* :func:`measure_ghz`: core clock in GHz per register width (dependent-add chains);
* :func:`fp32_peak` / :func:`int8_peak`: fp32 FMA and int8 dot-product throughput of one core
  in GMAC/s (giga multiply-accumulates per second), from independent accumulator chains;
* :data:`PORTS`: vector ALU ports per register width by LLVM CPU name (a model of the
  microarchitecture, printed where it is used);
* :func:`allocator_arg` / :func:`use_allocator`: ``--allocator`` as ``confbench run`` has it;
* :func:`host_cpu`, :func:`uptime`.
"""
from __future__ import annotations

import ctypes
import os
import threading
import time

#: vector ALU ports per register width (bits) by LLVM CPU name: the microarchitecture model
#: behind the bound (Intel server cores with AVX-512: 512-bit uops on ports 0+5, 256/128-bit
#: on 0+1+5; Zen 2/3: four 256-bit FP/vector pipes; Zen 4: 256-bit pipes, 512-bit double-pumped)
PORTS = {
    **{c: {512: 2, 256: 3, 128: 3} for c in ("skylake-avx512", "cascadelake", "cooperlake",
                                              "icelake-server", "icelake-client", "tigerlake",
                                              "rocketlake", "sapphirerapids", "emeraldrapids",
                                              "graniterapids")},
    **{c: {256: 3, 128: 3} for c in ("haswell", "broadwell", "skylake", "alderlake", "raptorlake")},
    "znver1": {256: 2, 128: 4},
    **{c: {256: 4, 128: 4} for c in ("znver2", "znver3")},
    "znver4": {512: 2, 256: 4, 128: 4},
    "znver5": {512: 4, 256: 4, 128: 4},
}


def host_cpu():
    """(LLVM CPU name, sorted tuple of enabled LLVM CPU features): confbench's own reading."""
    from confbench.methods.ddcv import jit

    return jit.host_cpu()


def asm_loop(ops, clobbers, setup=()):
    """(ctypes fn(n), engine): ``setup`` instructions once, then n iterations of ``ops``.

    ``ops``: list of AT&T instructions (``$`` written ``$$``); ``clobbers``: the registers they
    write, as LLVM constraint strings (``"~{zmm0}"``). Keep the engine alive while calling fn."""
    import llvmlite.binding as llvm

    llvm.initialize_native_target()
    llvm.initialize_native_asmprinter()
    llvm.initialize_native_asmparser()
    pre = "".join(f"{s}\\0A" for s in setup)
    body = "\\0A".join(ops)
    clob = "".join(f",{c}" for c in clobbers)
    ir = ("define void @spin(i64 %n) {\nentry:\n"
          f'  call void asm sideeffect "{pre}movq $0, %rcx\\0A1:\\0A{body}\\0Adecq %rcx\\0Ajnz 1b", '
          f'"r,~{{rcx}}{clob},~{{cc}}"(i64 %n)\n  ret void\n}}\n')
    tm = llvm.Target.from_triple(llvm.get_process_triple()).create_target_machine(
        cpu=llvm.get_host_cpu_name(), features=llvm.get_host_cpu_features().flatten(), opt=2,
        codemodel="jitdefault")  # one per engine (the engine owns it)
    mod = llvm.parse_assembly(ir)
    mod.triple = tm.triple
    ee = llvm.create_mcjit_compiler(mod, tm)
    ee.finalize_object()
    return ctypes.CFUNCTYPE(None, ctypes.c_int64)(ee.get_function_address("spin")), ee


def spin_kernel(op="addq $$1, %rax", clobber="~{rax}"):
    """(ctypes fn(n), engine): n iterations of 100 dependent 1-cycle ``op`` (releases the GIL)."""
    return asm_loop([op] * 100, clobber.split(","))


def available_cores(nthreads, repeats=5):
    """How many cores this process gets now: the throughput of ``nthreads`` concurrent scalar
    spin loops over that of one (best of ``repeats``; other processes' load lowers it)."""
    spin, _ee = spin_kernel()
    return concurrent_throughput(lambda: spin(1_000_000), nthreads, repeats)


def concurrent_throughput(fn, nthreads, repeats=5):
    """Throughput of ``nthreads`` concurrent independent calls of ``fn`` (each on its own thread,
    e.g. a whole frame on one thread) over that of one call alone, best of ``repeats`` each. For a
    kernel that releases the GIL this is what the hardware gives ``nthreads`` copies of that
    kernel's instruction mix now (shared caches, memory bandwidth, clocks, other processes): the
    ceiling of any split of one call's work over ``nthreads`` threads."""
    def run(k):
        ths = [threading.Thread(target=fn) for _ in range(k)]
        t0 = time.perf_counter()
        for t in ths:
            t.start()
        for t in ths:
            t.join()
        return time.perf_counter() - t0

    fn()
    one = min(run(1) for _ in range(repeats))
    many = min(run(nthreads) for _ in range(repeats))
    return nthreads * one / many


def _best_rate(fn, n, per_iter, repeats):
    """Best of ``repeats`` runs of fn(n): ``per_iter`` units per iteration, in units/ns (G/s)."""
    best = 0.0
    fn(n)
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(n)
        best = max(best, n * per_iter / (time.perf_counter() - t0) / 1e9)
    return best


def measure_ghz(repeats=300):
    """Core clock in GHz per register width: a loop of 100 dependent 1-cycle adds (scalar
    ``add``, and ``vpaddd`` on xmm / ymm / zmm registers, whose clock the CPU may lower for
    wide vectors), 2·10⁶ cycles a run (shorter than a scheduler time slice), best of
    ``repeats`` runs. Returns {0: scalar, 128, 256, 512: GHz} (the widths
    the host can run)."""
    feats = set(host_cpu()[1])
    chains = {0: ("addq $$1, %rax", "~{rax}"), 128: ("vpaddd %xmm1, %xmm0, %xmm0", "~{xmm0},~{xmm1}")}
    if "avx2" in feats:
        chains[256] = ("vpaddd %ymm1, %ymm0, %ymm0", "~{ymm0},~{ymm1}")
    if "avx512f" in feats:
        chains[512] = ("vpaddd %zmm1, %zmm0, %zmm0", "~{zmm0},~{zmm1}")
    out = {}
    for width, (op, clob) in chains.items():
        spin, _ee = spin_kernel(op, clob)
        out[width] = _best_rate(spin, 20_000, 100, repeats)
    return out


def _regs(width):
    return ("zmm", 32) if width == 512 else ("ymm", 16)


def fp32_peak(width, accumulators=12, repeats=60):
    """fp32 FMA throughput of one core at ``width`` bits (256 or 512), GMAC/s: ``accumulators``
    independent ``vfmadd231ps`` chains (latency 4-5 cycles x 2 ports needs >= 10), 8 rounds of
    them per iteration, inputs zeroed (no denormal assists). Returns (GMAC/s, instructions/ns)."""
    r, nreg = _regs(width)
    if accumulators + 2 > (16 if r == "ymm" else nreg):
        raise ValueError(f"{accumulators} accumulators do not fit the {r} registers")
    a, b = accumulators, accumulators + 1
    ops = [f"vfmadd231ps %{r}{b}, %{r}{a}, %{r}{i}" for _ in range(8) for i in range(accumulators)]
    setup = [f"vpxor %{r}{i}, %{r}{i}, %{r}{i}" if r == "ymm" else f"vpxord %{r}{i}, %{r}{i}, %{r}{i}"
             for i in range(accumulators + 2)]
    fn, _ee = asm_loop(ops, [f"~{{{r}{i}}}" for i in range(accumulators + 2)], setup)
    ins = _best_rate(fn, 20_000, len(ops), repeats)
    return ins * width / 32, ins


def int8_peak(width, vnni, groups=None, repeats=60):
    """int8 dot-product throughput of one core at ``width`` bits, GMAC/s (u8 x s8 products
    accumulated in int32), independent accumulator chains, 8 rounds per iteration:

    * ``vnni``: ``vpdpbusd`` (one instruction per width/8 MACs), 12 accumulators;
    * else the AVX2 / AVX-512BW sequence onnxruntime's MLAS uses without VNNI:
      ``vpmaddubsw`` (u8 x s8 pairs to s16, saturating) + ``vpmaddwd`` with ones (to s32) +
      ``vpaddd`` into the accumulator: three instructions per width/8 MACs; 6 groups.
    Returns (GMAC/s, instructions/ns)."""
    r, _ = _regs(width)
    z = (lambda i: f"vpxor %{r}{i}, %{r}{i}, %{r}{i}") if r == "ymm" else (lambda i: f"vpxord %{r}{i}, %{r}{i}, %{r}{i}")
    if vnni:
        g = groups or 12
        a, b = g, g + 1
        ops = [f"vpdpbusd %{r}{b}, %{r}{a}, %{r}{i}" for _ in range(8) for i in range(g)]
        used = g + 2
    else:
        g = groups or 6
        a, b, one = 2 * g, 2 * g + 1, 2 * g + 2
        ops = []
        for _ in range(8):
            for i in range(g):
                t, acc = g + i, i
                ops += [f"vpmaddubsw %{r}{b}, %{r}{a}, %{r}{t}", f"vpmaddwd %{r}{one}, %{r}{t}, %{r}{t}",
                        f"vpaddd %{r}{t}, %{r}{acc}, %{r}{acc}"]
        used = 2 * g + 3
    if used > 16 and r == "ymm":
        raise ValueError(f"{used} ymm registers needed, 16 exist")
    fn, _ee = asm_loop(ops, [f"~{{{r}{i}}}" for i in range(used)], [z(i) for i in range(used)])
    ins = _best_rate(fn, 20_000, len(ops), repeats)
    macs_per_ins = width // 8 / (1 if vnni else 3)
    return ins * macs_per_ins, ins


def uptime():
    """The 1, 5 and 15-minute run-queue averages of /proc/loadavg, as one string."""
    return "/proc/loadavg " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def allocator_arg(ap):
    """Add ``--allocator`` to a benchmark's parser: :mod:`confbench.allocator`'s policies, default
    ``reuse`` as in ``confbench run`` (timed calls after the warm-up reuse its freed blocks, as
    the frames after a run's first do); ``system`` gives fresh pages to every call."""
    from confbench.allocator import POLICIES

    ap.add_argument("--allocator", choices=POLICIES, default="reuse",
                    help="reuse (default, as confbench run) or system (fresh pages every call)")


def use_allocator(policy: str) -> str:
    """Put ``policy`` in force in this process; returns the line the benchmark prints."""
    from confbench.allocator import apply

    rec = apply(policy)
    extra = (f", blocks up to {rec['mmap_threshold_bytes'] >> 20} MiB reused" if rec["policy"] == "reuse" else
             f" (asked {rec['requested']}: {rec['note']})" if "requested" in rec else "")
    return f"allocator: {rec['policy']} ({rec['allocator']}{extra})"
