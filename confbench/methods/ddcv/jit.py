"""Compile the explicit-SIMD DDCV kernels (:mod:`.irgen`) with llvmlite (numba's own LLVM
binding) for one instruction set, once per process, and report what the host supports.

The target machine is the host CPU (``llvm.get_host_cpu_name()``, its scheduling model) with
the host's features, minus every AVX-512 feature for the AVX2 design: the AVX2 kernels of an
AVX-512 host are therefore the code an AVX2-only CPU of the same family would run.
"""
from __future__ import annotations

import ctypes
import functools
import threading
from dataclasses import dataclass

from ...errors import ConfigError
from . import irgen, irgen_ref
from .irgen import Isa

_CACHE = {}
_LOCK = threading.Lock()


@functools.lru_cache(maxsize=1)
def host_cpu():
    """(LLVM CPU name, sorted tuple of the host's enabled LLVM CPU features); read once."""
    import llvmlite.binding as llvm

    feats = llvm.get_host_cpu_features()
    return llvm.get_host_cpu_name(), tuple(sorted(k for k, v in feats.items() if v))


def isa_missing(isa: Isa):
    """The CPU features ``isa`` needs that this host lacks (empty tuple: it can run here)."""
    import platform

    if platform.machine().lower() not in ("x86_64", "amd64"):
        return ("x86-64 CPU (host is " + platform.machine() + ")",)
    have = set(host_cpu()[1])
    return tuple(f for f in isa.need if f not in have)


def require(isa: Isa, backend: str):
    """ConfigError (one line naming the backend and what is missing) unless ``isa`` runs here."""
    miss = isa_missing(isa)
    if miss:
        raise ConfigError(f"ddcv: backend {backend!r} cannot run on this host "
                          f"({host_cpu()[0]}): missing {', '.join(miss)}")


def _target_machine(isa: Isa):
    import llvmlite.binding as llvm

    llvm.initialize_native_target()
    llvm.initialize_native_asmprinter()
    llvm.initialize_native_asmparser()  # inline asm (masked vpsubw)
    feats = llvm.get_host_cpu_features()
    if not isa.masked:
        for k in list(feats):
            if k.startswith("avx512") or k.startswith("amx") or k in ("avx10.1-256", "avx10.1-512", "evex512"):
                feats[k] = False
    target = llvm.Target.from_triple(llvm.get_process_triple())
    return target.create_target_machine(cpu=llvm.get_host_cpu_name(), features=feats.flatten(),
                                        opt=3, codemodel="jitdefault")


@dataclass
class Kernel:
    """A compiled kernel: ``fn`` (ctypes, releases the GIL), its assembly and IR text."""
    fn: object
    asm: str
    ir: str
    isa: Isa
    engine: object  # keeps the machine code alive


_PROTO = {
    "gamma": (None, "P", "P", "I", "I", "I", "I", "P", "P"),
    "votes": (None, "P", "P", "I", "I", "I", "I", "P", "I", "F", "F", "F", "F"),
    "ref-den-h": (None, "P", "P", "I", "I", "I", "I", "P", "I"),
    "ref-den-v": (None, "P", "I", "I", "I", "I", "P", "I"),
    "ref-gamma": (None, "P", "P", "I", "I", "I", "I", "I", "P", "P", "P"),
    "ref-votes": (None, "P", "P", "I", "I", "I", "I", "P", "I", "F", "F", "F", "F", "F"),
    "votes-fused": (None, "P", "P", "I", "I", "I", "I", "P", "I", "F", "F", "F", "F", "P", "P", "I",
                    "I", "F", "I"),
}


def kernel(kind: str, offsets, isa: Isa, printed: bool = False) -> Kernel:
    """The compiled ``kind`` kernel for ``isa``, compiled at first use in the process (a few
    hundred ms) and cached. ``offsets`` by kind: "gamma" | "votes" | "votes-fused": the forward
    (di, dj) pairs; "ref-votes": (di, dj permuted, integer weight) triples; "ref-den-h": the
    float64 tap weights w1; "ref-den-v": (dilation, w1 tuple); "ref-gamma": the gamma
    window's (di, dj) within one pixel, centre included, in the reference's order. Raises
    ConfigError when the host cannot run ``isa``."""
    key = (kind, tuple(offsets), isa.name, bool(printed))
    with _LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            return hit
        require(isa, "simd-" + isa.name)
        import llvmlite.binding as llvm

        if kind == "gamma":
            text = irgen.ir_gamma(list(offsets), isa)
        elif kind == "ref-votes":
            text = irgen_ref.ir_ref_votes(list(offsets), isa)
        elif kind == "ref-den-h":
            text = irgen_ref.ir_ref_den_h(list(offsets), isa)
        elif kind == "ref-den-v":
            text = irgen_ref.ir_ref_den_v(list(offsets[1]), offsets[0], isa)
        elif kind == "ref-gamma":
            text = irgen_ref.ir_ref_gamma(list(offsets), isa)
        else:
            text = irgen.ir_votes(list(offsets), printed, isa, fuse=kind == "votes-fused")
        tm = _target_machine(isa)
        mod = llvm.parse_assembly(text)
        mod.triple = tm.triple
        mod.data_layout = str(tm.target_data)
        mod.verify()
        pb = llvm.create_pass_builder(tm, llvm.create_pipeline_tuning_options(speed_level=3))
        pb.getModulePassManager().run(mod, pb)
        asm = tm.emit_assembly(mod)
        ee = llvm.create_mcjit_compiler(mod, tm)
        ee.finalize_object()
        types = {"P": ctypes.c_void_p, "I": ctypes.c_int64, "F": ctypes.c_float, None: None}
        proto = ctypes.CFUNCTYPE(*[types[t] for t in _PROTO[kind]])
        hit = _CACHE[key] = Kernel(proto(ee.get_function_address("kernel")), asm, text, isa, (ee, mod))
        return hit
