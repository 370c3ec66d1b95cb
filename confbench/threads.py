"""How many threads the numeric libraries of this process may use (executors cap their workers)."""
from __future__ import annotations

import os

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def cap_threads(n: int) -> None:
    """Limit this process's numeric libraries to ``n`` threads (call before heavy imports)."""
    for v in THREAD_VARS:
        os.environ[v] = str(n)
    os.environ["CONFBENCH_ORT_THREADS"] = str(n)
    try:
        import cv2

        cv2.setNumThreads(n)
    except Exception:
        pass
    try:
        import numba

        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    except Exception:
        pass
