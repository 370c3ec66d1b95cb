"""How many threads the numeric libraries of this process may use (executors cap their workers)."""
from __future__ import annotations

import os
import sys

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def cap_threads(n: int) -> None:
    """Limit this process's numeric libraries to ``n`` threads (call before heavy imports).

    Once numba is imported (a Dask worker imports it before the first task), its thread-pool size
    is fixed by the value it read then: changing ``NUMBA_NUM_THREADS`` afterwards makes the next
    compilation fail ("Cannot set NUMBA_NUM_THREADS to a different value once the threads have
    been launched"), so then only ``numba.set_num_threads`` caps it."""
    numba_loaded = "numba" in sys.modules
    for v in THREAD_VARS:
        if not (v == "NUMBA_NUM_THREADS" and numba_loaded):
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
