"""Compile the explicit-SIMD DDCV kernels (:mod:`.irgen`) with llvmlite (numba's own LLVM
binding) for one instruction set, once per process, and report what the host supports.

Object code is cached on disk like numba's ``cache=True``: ``$CONFBENCH_CACHE/ddcv-kernels/<key>.o``
where the key is a digest of the IR text, target triple, host CPU name and the features passed,
the LLVM and llvmlite versions and the optimisation level, so any change to any of them compiles
afresh. Each file holds the SHA-256 of its payload first: a damaged or foreign file is compiled
again and overwritten, never loaded. A hit skips ~0.3-0.8 s of optimisation and code generation
per kernel in every new process (pool and Dask workers, each CLI call).

The target machine is the host CPU (``llvm.get_host_cpu_name()``, its scheduling model) with
the host's features, minus every AVX-512 feature for the AVX2 design: the AVX2 kernels of an
AVX-512 host are therefore the code an AVX2-only CPU of the same family would run.
"""
from __future__ import annotations

import ctypes
import functools
import hashlib
import threading
from dataclasses import dataclass

from ...atomic import atomic_write_bytes
from ...cachedir import cache_root
from ...errors import ConfigError
from . import irgen, irgen_ref
from .irgen import Isa

_CACHE = {}
_LOCK = threading.Lock()
#: every engine made, kept for the life of the process (as numba keeps its own): llvmlite's
#: disposal of an engine with an object cache set crashes the process
_ENGINES = []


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


@functools.lru_cache(maxsize=None)
def _target_machine(isa: Isa):
    """(LLVM target machine for the host CPU with ``isa``'s features, the features string)."""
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
    tm = target.create_target_machine(cpu=llvm.get_host_cpu_name(), features=feats.flatten(),
                                      opt=3, codemodel="jitdefault")
    return tm, feats.flatten()


def _optimised(text: str, tm):
    """The parsed, verified module of ``text`` after LLVM's -O3 pipeline for ``tm``."""
    import llvmlite.binding as llvm

    mod = llvm.parse_assembly(text)
    mod.triple = tm.triple
    mod.data_layout = str(tm.target_data)
    mod.verify()
    pb = llvm.create_pass_builder(tm, llvm.create_pipeline_tuning_options(speed_level=3))
    pb.getModulePassManager().run(mod, pb)
    return mod


def object_path(text: str, isa: Isa):
    """Where the object code of IR ``text`` compiled for ``isa`` on this host is cached."""
    import llvmlite
    import llvmlite.binding as llvm

    tm, feats = _target_machine(isa)
    key = "\0".join([text, tm.triple, llvm.get_host_cpu_name(), feats, "O3",
                     ".".join(map(str, llvm.llvm_version_info)), llvmlite.__version__])
    return cache_root() / "ddcv-kernels" / f"{hashlib.sha256(key.encode()).hexdigest()}.o"


def _cached_object(path):
    """The object code stored at ``path``, or None when absent or its digest does not match."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    digest, obj = data[:32], data[32:]
    return obj if obj and hashlib.sha256(obj).digest() == digest else None


def _engine(text: str, isa: Isa):
    """(execution engine holding the kernel of IR ``text`` for ``isa``, "cached" | "compiled"):
    the object code from the disk cache when a valid one is there (LLVM's object cache hook:
    no optimisation or code generation), else optimised, compiled and stored."""
    import llvmlite.binding as llvm

    tm, _ = _target_machine(isa)
    path = object_path(text, isa)
    obj = _cached_object(path)
    if obj is None:
        mod = _optimised(text, tm)
    else:
        mod = llvm.parse_assembly(text)
        mod.triple, mod.data_layout = tm.triple, str(tm.target_data)
    ee = llvm.create_mcjit_compiler(mod, tm)

    def store(_module, compiled: bytes):
        try:
            atomic_write_bytes(path, hashlib.sha256(compiled).digest() + compiled)
        except OSError:  # still compiled, only not remembered (read-only cache)
            pass

    ee.set_object_cache(notify_func=store if obj is None else None, getbuffer_func=lambda _module: obj)
    ee.finalize_object()
    _ENGINES.append((ee, mod))
    return ee, mod, ("compiled" if obj is None else "cached")


@dataclass
class Kernel:
    """A compiled kernel: ``fn`` (ctypes, releases the GIL), its IR text and, on demand, its
    assembly (``asm``: compiled again from the IR, as benchmarks and tests read it)."""
    fn: object
    ir: str
    isa: Isa
    engine: object  # (engine, module); _ENGINES keeps them for the life of the process
    how: str = "compiled"  # or "cached": the object code came from the disk cache

    @functools.cached_property
    def asm(self) -> str:
        tm, _ = _target_machine(self.isa)
        return tm.emit_assembly(_optimised(self.ir, tm))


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
    hundred ms; loaded from the disk cache when compiled before) and kept. ``offsets`` by kind: "gamma" | "votes" | "votes-fused": the forward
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
        ee, mod, how = _engine(text, isa)
        types = {"P": ctypes.c_void_p, "I": ctypes.c_int64, "F": ctypes.c_float, None: None}
        proto = ctypes.CFUNCTYPE(*[types[t] for t in _PROTO[kind]])
        hit = _CACHE[key] = Kernel(proto(ee.get_function_address("kernel")), text, isa, (ee, mod), how)
        return hit
