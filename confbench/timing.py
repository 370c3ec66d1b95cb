"""Time-per-megapixel harness and machine description.

Times a callable with warm-up runs and N timed repeats and reports the median
wall time (``time.perf_counter``). Only the call is timed: file I/O happens
before (inputs are already in memory) and after. Machine facts (CPU model,
threads, library versions, onnxruntime providers) go into every run.json.
"""
from __future__ import annotations

import os
import platform
import statistics
import time
from typing import Any, Callable, Dict, Tuple


def time_call(fn: Callable[[], Any], warmup: int = 1, repeats: int = 3) -> Tuple[Any, Dict[str, float]]:
    """Run ``fn`` ``warmup`` times untimed, then ``repeats`` times timed.

    Returns ``(last_result, stats)`` with ``stats`` = ``median_s``, ``min_s`` (wall),
    ``cpu_median_s`` (``time.process_time``: CPU of all threads of this process),
    ``repeats``, ``warmup``. ``repeats`` must be >= 1.
    """
    if repeats < 1:
        raise ValueError("repeats must be >= 1")
    result = None
    for _ in range(max(0, warmup)):
        result = fn()
    times, cpus = [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return result, {"median_s": statistics.median(times), "min_s": min(times),
                    "cpu_median_s": statistics.median(cpus), "repeats": repeats, "warmup": warmup}


def ms_per_megapixel(seconds: float, shape) -> float:
    """Milliseconds per megapixel (1 MP = 10**6 pixels) for a (H, W[, ...]) map."""
    h, w = int(shape[0]), int(shape[1])
    return seconds * 1e3 / (h * w / 1e6)


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def thread_settings() -> Dict[str, Any]:
    """Threads that the numeric libraries in use will run with."""
    info: Dict[str, Any] = {"cpu_count": os.cpu_count()}
    for var in ("OMP_NUM_THREADS", "NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        if var in os.environ:
            info[var] = os.environ[var]
    try:
        import numba

        info["numba_threads"] = numba.get_num_threads()
    except Exception:
        pass
    try:
        import cv2

        info["opencv_threads"] = cv2.getNumThreads()
    except Exception:
        pass
    return info


def library_versions() -> Dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for pkg in ("confbench", "numpy", "scipy", "opencv-python-headless", "onnxruntime", "numba",
                "pandas", "matplotlib", "scikit-image", "ai-edge-litert", "torch", "dask", "distributed"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            pass
    return out


def onnx_providers() -> list:
    try:
        import onnxruntime as ort

        return ort.get_available_providers()
    except Exception:
        return []


def gpu_name() -> str:
    """Name of an NVIDIA GPU if ``nvidia-smi`` reports one, else ''."""
    import shutil
    import subprocess

    if not shutil.which("nvidia-smi"):
        return ""
    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"],
                             capture_output=True, text=True, timeout=10)
        return out.stdout.strip().splitlines()[0] if out.returncode == 0 and out.stdout.strip() else ""
    except Exception:
        return ""


def machine_info() -> Dict[str, Any]:
    return {"host": platform.node(), "platform": platform.platform(), "cpu": cpu_model(),
            "threads": thread_settings(), "onnxruntime_providers": onnx_providers(),
            "gpu": gpu_name(), "versions": library_versions()}
