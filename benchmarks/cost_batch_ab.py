"""Two whole-frame figures of issue #24, small enough to run interleaved on two checkouts (A/B).

    PYTHONPATH=/path/to/checkout nice -n 10 python benchmarks/cost_batch_ab.py LABEL [--repeats 3]

Times, in the confbench on ``PYTHONPATH``, on the frame of ``cost_measures_speed.py``
(KITTI 2015 000046_10 when the shared data is there, else its synthetic pair), D = 192, 2 threads:

* ``adcensus-sgm``, 8 paths, left volume only: the whole ``compute_adcensus`` call;
* all 24 cost-volume measures as the runner runs them (``cost_measures_speed.py``'s "all 24 whole
  methods batched"): the shared batch hook once, then every method, the self-matching memo cleared.

Prints the median of ``--repeats`` calls after one warm-up, wall seconds and CPU seconds
(``time.process_time``: every thread of the process), the allocator policy (``--allocator``:
``reuse``, the default as in ``confbench run``, or ``system``: fresh pages every call) and
/proc/loadavg. On a machine shared with other work compare CPU figures of runs interleaved in
time (A, B, A, B), not single runs.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def median_call(fn, repeats: int):
    """(median wall s, median CPU s) of ``repeats`` calls of ``fn`` after one warm-up call."""
    fn()
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return sorted(walls)[repeats // 2], sorted(cpus)[repeats // 2]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("label", help="printed at the start of the line (e.g. the commit)")
    ap.add_argument("--repeats", type=int, default=3)
    import host

    host.allocator_arg(ap)
    a = ap.parse_args()
    alloc = host.use_allocator(a.allocator)

    import numba

    from cost_measures_speed import load_pair

    from confbench.frame import Inputs
    from confbench.inputs.adcensus import compute_adcensus
    from confbench.methods import cost_fused as F
    from confbench.methods import cost_measures as cm
    from confbench.methods import get_method

    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    L, R, what = load_pair()
    mp = L.shape[0] * L.shape[1] / 1e6
    sgm = median_call(lambda: compute_adcensus(L, R, "adcensus-sgm", params=dict(threads=2, num_disparities=192, paths=8),
                                               with_right=False, right_volume=False), a.repeats)
    vols = compute_adcensus(L, R, "adcensus", params=dict(threads=2, num_disparities=192))
    inp = Inputs(disparity=vols.disparity, right_disparity=vols.right_disparity, left_image=L, right_image=R,
                 cost_volume=vols.cost_volume, right_cost_volume=vols.right_cost_volume)
    meths = [get_method(n) for n in cm.COST_MEASURES]
    batched = [m for m in meths if m.record.batch is not None]

    def together():
        cm._SELF_CACHE.clear()
        batched[0].record.batch(inp, batched)  # the hook the runner calls once for all of them
        try:
            return [m(inp) for m in meths]
        finally:
            F.release(inp)
            inp.extra.clear()

    t24 = median_call(together, a.repeats)
    print(f"{a.label}: {what}; adcensus-sgm 8 paths, left volume: wall {sgm[0]:.2f} s, CPU {sgm[1]:.2f} s | "
          f"all {len(meths)} measures batched: wall {t24[0] / mp * 1e3:.0f} ms/MP, CPU {t24[1] / mp * 1e3:.0f} ms/MP | "
          f"{alloc} | load average {os.getloadavg()[0]:.1f}", flush=True)


if __name__ == "__main__":
    main()
