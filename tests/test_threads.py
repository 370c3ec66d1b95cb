"""cap_threads in a process that has already imported numba (as a Dask worker has before its first
task): numba's later compilations must still work, with the cap in force."""
import os
import subprocess
import sys

SCRIPT = r"""
import numba, numpy as np
from numba.np.ufunc import parallel
from confbench.threads import cap_threads
assert numba.config.NUMBA_NUM_THREADS == 2
cap_threads(1)
assert parallel._is_initialized  # set_num_threads launched the pool
@numba.njit
def f(x):
    return x.sum()
print(f(np.ones(3)), numba.get_num_threads())
"""


def test_cap_threads_after_numba_import_keeps_numba_compiling():
    env = dict(os.environ, NUMBA_NUM_THREADS="2")  # a 2-thread pool whatever this machine's cores
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["3.0", "1"]
