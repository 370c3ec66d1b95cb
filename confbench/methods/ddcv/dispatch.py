"""Which compiled DDCV backend runs on this host (``backend="numba"``, the default), for each
kernel family: ``variant="ddcv"`` (the paper variant) and ``variant="ddcv-ref"`` (the
reference variant), each with its own choice.

All compiled backends are bitwise equal to the NumPy reference, so the choice changes speed
only. Candidates (both variants): the explicit-SIMD designs the CPU can run (``simd-avx512``
needs AVX-512 F/BW/VL, ``simd-avx2`` needs AVX2; x86-64 only) and the portable ``numba-auto``
(any CPU numba supports, ARM included). The choice is, in this order:

1. ``$CONFBENCH_DDCV_BACKEND`` (any name of ``params.BACKENDS`` but "numba"): used as given,
   for both variants; a backend the host cannot run is a one-line ConfigError naming it and
   what is missing;
2. a one-time measured choice per host and variant, cached as JSON under
   ``$CONFBENCH_CACHE/ddcv-dispatch/`` (default ``~/.cache/confbench``; the paper variant's
   file ``<host key>.json``, the reference variant's ``ref-<host key>.json``), the host key
   made of the LLVM CPU name, its feature set, the confbench / numba / llvmlite versions and
   a digest of the kernel sources: each candidate runs the variant's default parameters on a
   seeded synthetic 375×1242 frame (KITTI size; interleaved, best of 3 wall times, ms per
   megapixel; ddcv-ref without the left-right step); the outputs must be bitwise equal; the
   fastest wins. Processes that start at once (a pool's workers on a fresh install) take turns
   on a lock file beside the cache file: one measures, the others read its choice.

:func:`selected_backend` returns the :class:`Choice` (backend, ISA, how it was chosen, the
measured times) for the run records.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ...cachedir import cache_root
from ...errors import ConfigError
from ...filelock import exclusive
from . import jit, runtime
from .irgen import AVX2, AVX512
from .params import BACKENDS, paper_spec

ENV = "CONFBENCH_DDCV_BACKEND"
SIMD_ISA = {"simd-avx512": AVX512, "simd-avx2": AVX2}
COMPILED = ("simd-avx512", "simd-avx2", "numba-auto")
#: the kernel families with a dispatch choice of their own: variant -> cache file prefix
VARIANTS = {"ddcv": "", "ddcv-ref": "ref-"}
_LOCK = threading.Lock()
_MEMO = {}


@dataclass(frozen=True)
class Choice:
    """The backend ``backend="numba"`` runs on this host for ``variant`` and why.

    ``isa``: the instruction set its kernels are compiled for; ``how``: "env" (the override),
    "measured" (timed now and cached at ``cache``) or "cached" (read from ``cache``);
    ``ms_per_mp``: the measured candidates (wall ms per megapixel, best of 3)."""
    backend: str
    isa: str
    cpu: str
    how: str
    cache: str = ""
    ms_per_mp: dict = field(default_factory=dict)
    variant: str = "ddcv"

    def as_dict(self) -> dict:
        return asdict(self)


def isa_of(backend: str) -> str:
    """The instruction set a backend's kernels use on this host (a short description)."""
    if backend in SIMD_ISA:
        return SIMD_ISA[backend].describe()
    if backend == "numba-auto":
        return f"numba auto-vectorised for {jit.host_cpu()[0]} (LLVM picks the vector width)"
    if backend == "numpy":
        return "NumPy (no compiled DDCV kernel)"
    raise ConfigError(f"ddcv: unknown backend {backend!r}")


def check_runnable(backend: str) -> None:
    """ConfigError (one line) when ``backend`` cannot run on this host."""
    if backend not in BACKENDS or backend == "numba":
        raise ConfigError(f"ddcv: {ENV}={backend!r} is not one of {BACKENDS[1:]}")
    if backend in SIMD_ISA:
        jit.require(SIMD_ISA[backend], backend)


def candidates():
    """The compiled backends this host can run, fastest-designed first."""
    return [b for b in COMPILED if b not in SIMD_ISA or not jit.isa_missing(SIMD_ISA[b])]


def _kernel_digest() -> str:
    """sha256 of the kernel sources (a changed kernel invalidates a measured choice)."""
    h = hashlib.sha256()
    for name in ("irgen.py", "irgen_ref.py", "jit.py", "runtime.py", "kernels_numba.py"):
        h.update((Path(__file__).with_name(name)).read_bytes())
    return h.hexdigest()


def host_key() -> str:
    """Cache key of this host: CPU name + features + confbench/numba/llvmlite versions (and
    a digest of the kernel sources)."""
    import llvmlite
    import numba

    from ... import __version__

    cpu, feats = jit.host_cpu()
    text = json.dumps([cpu, feats, __version__, numba.__version__, llvmlite.__version__, _kernel_digest()])
    return f"{cpu}-{hashlib.sha256(text.encode()).hexdigest()[:16]}"


def _variant(variant: str) -> str:
    if variant not in VARIANTS:
        raise ConfigError(f"ddcv dispatch: variant {variant!r} is not one of {tuple(VARIANTS)}")
    return variant


def cache_path(variant: str = "ddcv") -> Path:
    """The JSON file of ``variant``'s measured choice on this host (see the module docstring)."""
    return cache_root() / "ddcv-dispatch" / f"{VARIANTS[_variant(variant)]}{host_key()}.json"


def synthetic_maps(H=375, W=1242, seed=0):
    """A smooth prior and a disparity following it with noise, outliers and 5 % NaN."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    R = (np.sin(x / 37.0) + np.cos(y / 23.0)).astype(np.float32)
    D = (20.0 * R + 40.0 + rng.normal(scale=0.7, size=(H, W))).astype(np.float32)
    D[rng.random((H, W)) < 0.05] = np.nan
    return D, R


def run_backend(backend, D, R, spec):
    """(conf, gamma) of the paper variant on one compiled backend (``D``/``R`` float32, C)."""
    if backend in SIMD_ISA:
        return runtime.paper_simd(D, R, spec, SIMD_ISA[backend])
    return runtime.paper_auto(D, R, spec)


#: variant -> fn(backend, D, R) giving its default parameters' confidence map on one concrete
#: backend; ddcv-ref's is registered by :mod:`.refvariant` (which imports this module)
_RUNNERS = {"ddcv": lambda backend, D, R: run_backend(backend, D, R, paper_spec())[0]}


def register_runner(variant, fn):
    """Make ``fn(backend, D, R)`` the confidence map :func:`measure` times for ``variant``."""
    _RUNNERS[_variant(variant)] = fn


def run_variant(variant, backend, D, R):
    """The confidence map of ``variant``'s default parameters on one concrete backend (what
    :func:`measure` times)."""
    return _RUNNERS[_variant(variant)](backend, D, R)


def measure(backends, repeats=3, variant="ddcv"):
    """{backend: best wall ms per megapixel} of ``variant`` on :func:`synthetic_maps`
    (interleaved runs after a warm-up); raises RuntimeError if two backends' outputs differ in
    any bit."""
    D, R = synthetic_maps()
    ref = None
    for b in backends:
        out = run_variant(variant, b, D, R)  # warm-up: compile / load
        if ref is not None and not np.array_equal(out, ref):
            raise RuntimeError(f"{variant} dispatch: backend {b} differs from {backends[0]}")
        ref = out
    best = {b: float("inf") for b in backends}
    for _ in range(repeats):
        for b in backends:
            t0 = time.perf_counter()
            run_variant(variant, b, D, R)
            best[b] = min(best[b], time.perf_counter() - t0)
    return {b: round(1e3 * s / (D.size / 1e6), 3) for b, s in best.items()}


def _cached_choice(path, variant):
    """The choice stored at ``path`` if it names a backend this host can run, else None."""
    try:
        rec = json.loads(path.read_text())
        if rec.get("backend") in candidates():
            return Choice(rec["backend"], isa_of(rec["backend"]), jit.host_cpu()[0], "cached", str(path),
                          rec["ms_per_mp"], variant)
    except (OSError, ValueError, KeyError):
        pass
    return None


def _measured_choice(variant) -> Choice:
    """The cached choice, else one measured now under a lock on the cache file's ``.lock``
    beside it: of several processes starting at once, one measures and the others wait for its
    result (timings taken side by side would disturb each other, and each would pay the
    compilation of every candidate)."""
    path = cache_path(variant)
    choice = _cached_choice(path, variant)
    if choice is not None:
        return choice
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(exclusive(path.with_suffix(".lock")))
        except OSError:  # a read-only cache: measured unlocked; storing it fails below and says so
            pass
        return _cached_choice(path, variant) or _measure_and_store(path, variant)


def _measure_and_store(path, variant) -> Choice:
    from ...atomic import atomic_write_json

    cpu = jit.host_cpu()[0]
    ms = measure(candidates(), variant=variant)
    best = min(ms, key=ms.get)
    rec = {"backend": best, "ms_per_mp": ms, "cpu": cpu, "features": list(jit.host_cpu()[1]),
           "frame": f"375x1242 synthetic, default {variant} parameters", "variant": variant,
           "measured_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    try:
        atomic_write_json(path, rec)
    except OSError as e:  # still the measured choice, only not remembered
        return Choice(best, isa_of(best), cpu, f"measured (not cached: {e})", "", ms, variant)
    return Choice(best, isa_of(best), cpu, "measured", str(path), ms, variant)


def selected_backend(refresh: bool = False, variant: str = "ddcv") -> Choice:
    """The backend ``backend="numba"`` runs on this host for ``variant`` ("ddcv" | "ddcv-ref";
    see the module docstring); ``refresh`` re-measures it and rewrites its cache."""
    _variant(variant)
    env = os.environ.get(ENV, "").strip()
    if env:
        check_runnable(env)
        return Choice(env, isa_of(env), jit.host_cpu()[0], "env", variant=variant)
    with _LOCK:
        if refresh:
            _MEMO.pop(variant, None)
            try:
                cache_path(variant).unlink()
            except OSError:
                pass
        if variant not in _MEMO:
            _MEMO[variant] = _measured_choice(variant)
        return _MEMO[variant]
