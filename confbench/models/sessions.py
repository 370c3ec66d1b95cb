"""The one onnxruntime session factory every ONNX model in confbench goes through.

Settings, the same for CNN baselines, SEDNet's head, stereo networks and monocular priors:

* ``threads``: intra-op threads (0 = onnxruntime's default, all cores); inter-op threads 1;
* no CPU memory arena: activations of a full-resolution CNN are returned after each call
  instead of being kept by onnxruntime's allocator (bounded peak RSS across frames of
  different sizes). ``per_call_arena=True`` (the CNN confidence methods' tiled calls,
  ``confbench/methods/onnx_models.py`` ``run_file``; CCNN tiles frames above 384x384 px) turns the
  arena on, and the caller passes :func:`release_options` to the last
  ``run`` of each call: the tiles of one call reuse the same pages (fresh pages cost the kernel
  a fault and zeroing each: with the arena off a 375x1242 CCNN call took 109k minor faults and
  ~1 s/MP of system time, ~20 % of its CPU time, on a 2-vCPU Xeon VM) and the arena is shrunk after the call,
  so nothing is kept between calls either;
* graph optimisation level: ``ORT_ENABLE_ALL`` (onnxruntime's default; set explicitly). Audited
  with ``python benchmarks/baselines_speed.py --audit ccnn``: ALL (which adds the NCHWc layout
  transformer on AVX-512 CPUs) needed ~30 % less CPU than EXTENDED / BASIC / DISABLE;
* intra-op spinning off (``session.intra_op.allow_spinning = 0``): idle worker threads sleep
  instead of busy-waiting between operators, which on a shared machine gives the CPU to useful
  work (same audit: equal or lower CPU time and lower wall time under load with 2 threads; the
  CNNs' large convolutions leave nothing to gain from spinning on a quiet one);
* execution providers: :func:`resolve_providers` (a requested provider that is not available
  is an error, never a silent CPU fallback).

Sessions are cached per (resolved path, mtime, size, threads, providers, per_call_arena), so a
changed model file is reloaded and a repeated call is free. Errors name the file.
"""
from __future__ import annotations

import threading
from pathlib import Path
from typing import Dict, Tuple

from ..errors import ConfigError, FormatError

_SESSIONS: Dict[Tuple, object] = {}
_LOCK = threading.Lock()


def resolve_providers(providers) -> list:
    """Requested execution providers that this onnxruntime offers (CPU always last).

    ``providers``: None / "cpu" -> CPU; "cuda" -> CUDA; a comma-separated string or a list of
    onnxruntime provider names. A requested provider this onnxruntime does not offer is an
    error (no silent fallback to the CPU), naming what is available.
    """
    import onnxruntime as ort

    avail = set(ort.get_available_providers())
    if providers is None or providers == "cpu":
        req = []
    elif providers == "cuda":
        req = ["CUDAExecutionProvider"]
    elif isinstance(providers, str):
        req = [p.strip() for p in providers.split(",") if p.strip()]
    else:
        req = list(providers)
    missing = [p for p in req if p not in avail]
    if missing:
        raise ConfigError(f"onnxruntime execution provider(s) {missing} requested but not available "
                          f"(this onnxruntime offers {sorted(avail)}; for CUDA install onnxruntime-gpu)")
    out = [p for p in req if p != "CPUExecutionProvider"]
    return out + ["CPUExecutionProvider"]


def session_options(threads: int = 0, profile_prefix=None, per_call_arena: bool = False):
    """The ``onnxruntime.SessionOptions`` of every confbench session (module docstring).

    ``per_call_arena``: the CPU memory arena on (see the module docstring); ``profile_prefix``:
    turn on onnxruntime's per-node profiling, writing ``<prefix>_<date>.json`` (used by
    :mod:`confbench.models.ort_profile`; never by the methods)."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = int(threads or 0)
    so.inter_op_num_threads = 1
    so.enable_cpu_mem_arena = bool(per_call_arena)
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.log_severity_level = 3
    if profile_prefix:
        so.enable_profiling = True
        so.profile_file_prefix = str(profile_prefix)
    return so


def release_options():
    """``onnxruntime.RunOptions`` that shrink the session's CPU arena when the run ends: pass them
    to the last ``run`` of a call on a ``per_call_arena`` session (its memory is returned then)."""
    import onnxruntime as ort

    ro = ort.RunOptions()
    ro.add_run_config_entry("memory.enable_memory_arena_shrinkage", "cpu:0")
    return ro


def get_session(path, threads: int = 0, providers=None, what: str = "ONNX model", per_call_arena: bool = False):
    """A cached ``onnxruntime.InferenceSession`` for the model file ``path``.

    ``what`` names the model in errors (e.g. "SEDNet head ONNX model"); ``per_call_arena``: see the
    module docstring (the caller must then end each call with a run given :func:`release_options`)."""
    import onnxruntime as ort

    path = Path(path)
    if not path.is_file():
        raise FormatError(path, f"{what} file not found")
    provs = tuple(resolve_providers(providers))
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size, int(threads or 0), provs, bool(per_call_arena))
    with _LOCK:
        sess = _SESSIONS.get(key)
        if sess is None:
            try:
                sess = ort.InferenceSession(str(path), sess_options=session_options(threads, per_call_arena=per_call_arena),
                                            providers=list(provs))
            except Exception as exc:  # onnxruntime raises its own exception types
                raise FormatError(path, f"cannot be loaded as an {what} by onnxruntime "
                                        f"({type(exc).__name__}: {str(exc)[:300]})") from None
            _SESSIONS[key] = sess
    return sess
