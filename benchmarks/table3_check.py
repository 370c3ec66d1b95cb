"""Does Table III measure the method? DDCV's ms/MP as `confbench run` reports it, next to the
kernel benchmark's, on the same host in the same minutes.

    CONFBENCH_SHARED=/path/to/shared python benchmarks/table3_check.py [--workers 2] [--rounds 2]

Per round, alternating: (a) `benchmarks/ddcv_speed.py --threads T --repeats 5` (T = the threads
each worker of the run gets: 1 with --workers 2 on 2 cores), its median ms/MP of the dispatch's
choice at 375x1242; (b) `confbench run --dataset kitti2015 --inputs sgbm --methods ddcv --workers N
--repeats 3` on the shared KITTI 2015 frames and the same on MiddEval3 H, DDCV's Table III ms/MP
(median over frames; a warm-up per frame size, timing isolated). Printed: each figure, the ratio
run / benchmark (target <= 1.25) and KITTI / MiddEval3 H (target within 1.5x), with the host line.
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]


def bench_median(threads: int) -> float:
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "ddcv_speed.py"), "--threads", str(threads),
                          "--repeats", "5"], capture_output=True, text=True, check=True).stdout
    rows = [ln for ln in out.splitlines() if re.match(r"\s+ddcv\s+\S+\s+\*\s+%d\s" % threads, ln)]
    if not rows:
        sys.exit("table3_check: could not find the dispatch's ddcv row in ddcv_speed.py's output:\n" + out[-2000:])
    return float(rows[0].split()[4])


def run_median(args: list, out: Path) -> float:
    subprocess.run([sys.executable, "-m", "confbench", "run", *args, "--inputs", "sgbm", "--methods", "ddcv",
                    "--reldepth", "simulated", "--repeats", "3", "--out", str(out), "--quiet", "--no-plots",
                    "--force"], check=True, capture_output=True)
    pf = pd.read_csv(out / "per_frame.csv")
    return float(pf[(pf.method == "ddcv") & (pf.status == "ok")].ms_per_mp.median())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args(argv)
    shared = Path(os.environ.get("CONFBENCH_SHARED", ROOT.parent / "shared")) / "data"
    threads = max(1, (os.cpu_count() or 1) // a.workers)
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from host import uptime

    print(f"host: {open('/proc/cpuinfo').read().split('model name')[1].split(':')[1].splitlines()[0].strip()}, "
          f"{os.cpu_count()} cores; {uptime()}; workers {a.workers}, threads per worker {threads}")
    res = {"bench": [], "kitti": [], "middH": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(a.rounds):
            res["bench"].append(bench_median(threads))
            res["kitti"].append(run_median(["--dataset", "kitti2015", "--root", str(shared / "kitti2015"),
                                            "--workers", str(a.workers)], Path(tmp, f"k{r}")))
            res["middH"].append(run_median(["--dataset", "middlebury", "--root", str(shared / "middlebury" / "MiddEval3"),
                                            "--split", "H", "--workers", str(a.workers)], Path(tmp, f"m{r}")))
            print(f"round {r + 1}: ddcv_speed.py {threads} thread(s) {res['bench'][-1]:.2f} ms/MP; confbench run "
                  f"KITTI 2015 {res['kitti'][-1]:.2f}, MiddEval3 H {res['middH'][-1]:.2f} ms/MP", flush=True)
    b, k, m = (statistics.median(res[x]) for x in ("bench", "kitti", "middH"))
    ratio, across = k / b, max(k, m) / min(k, m)
    print(f"medians: ddcv_speed.py {b:.2f}, run KITTI 2015 {k:.2f}, run MiddEval3 H {m:.2f} ms/MP")
    print(f"run KITTI / benchmark = {ratio:.2f} (target <= 1.25: {'MET' if ratio <= 1.25 else 'NOT met'}); "
          f"KITTI vs MiddEval3 H = {across:.2f}x (target <= 1.5: {'MET' if across <= 1.5 else 'NOT met'}); "
          f"{uptime()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
