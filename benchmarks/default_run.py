"""The default run (``confbench run``, no arguments) per allocator policy, interleaved.

    python benchmarks/default_run.py [--pairs 2] [--allocators reuse,system]

One untimed run first fills a temporary ``$CONFBENCH_CACHE`` (the generated sample, DDCV's
dispatch choice, compiled kernels: what a user's second run finds); then ``--pairs`` rounds of
one run per policy (``--allocator``, :mod:`confbench.allocator`), each in a fresh output folder,
in alternating order. Prints per run the wall seconds, the child's user and system CPU seconds
and its peak resident memory (``os.wait4``), the machine and /proc/loadavg; then the median per
policy, the ratio against the first policy and whether every array of ``curves.npz`` is equal
across policies (results must not depend on the allocator). Each run is a user's ``confbench run``
with ``--quiet`` added (no progress bar); the temporary folder is removed at the end.
"""
from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def one_run(out: Path, policy: str, env: dict) -> dict:
    """Run ``confbench run --allocator policy --out out --quiet``; wall, CPU, peak RSS of the child."""
    cmd = [sys.executable, "-m", "confbench", "run", "--allocator", policy, "--out", str(out), "--quiet"]
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = p.stderr.read()
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise SystemExit(f"default_run: {' '.join(cmd)} failed ({p.returncode}): {err.decode()[-2000:]}")
    return {"wall": wall, "user": ru.ru_utime, "sys": ru.ru_stime, "rss_mb": ru.ru_maxrss / 1024}


def same_curves(a: Path, b: Path) -> bool:
    ca, cb = np.load(a / "curves.npz"), np.load(b / "curves.npz")
    return sorted(ca.files) == sorted(cb.files) and all(np.array_equal(ca[k], cb[k]) for k in ca.files)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pairs", type=int, default=2, help="rounds of one run per policy (default 2)")
    ap.add_argument("--allocators", default="reuse,system", help="policies, the first is the baseline")
    a = ap.parse_args()
    from confbench.allocator import check_policy

    policies = [check_policy(p) for p in a.allocators.split(",")]
    tmp = Path(tempfile.mkdtemp(prefix="confbench-default-run-"))
    try:
        return _timed(a, policies, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _timed(a, policies, tmp):
    """The runs of :func:`main` in the temporary folder ``tmp``; the exit status."""
    import host

    from confbench.timing import cpu_model

    env = {**os.environ, "CONFBENCH_CACHE": str(tmp / "cache")}
    print(f"host: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {cpu_model()}; LLVM cpu "
          f"{host.host_cpu()[0]}; {os.cpu_count()} cores; {platform.libc_ver()[0]} {platform.libc_ver()[1]}; "
          f"/proc/loadavg {os.getloadavg()[0]:.2f}", flush=True)
    w = one_run(tmp / "warm", policies[0], env)
    print(f"untimed first run (fills the cache: sample, dispatch, kernels): {w['wall']:.1f} s wall", flush=True)
    rows = {p: [] for p in policies}
    print(f"{'run':>3s} {'allocator':9s} {'wall s':>7s} {'user s':>7s} {'sys s':>6s} {'peak RSS MB':>11s} loadavg")
    k = 0
    for i in range(a.pairs):
        for p in (policies if i % 2 == 0 else policies[::-1]):
            k += 1
            r = one_run(tmp / f"{p}-{i}", p, env)
            rows[p].append(r)
            print(f"{k:3d} {p:9s} {r['wall']:7.1f} {r['user']:7.1f} {r['sys']:6.1f} {r['rss_mb']:11.0f} "
                  f"{os.getloadavg()[0]:.2f}", flush=True)
    med = {p: {f: float(np.median([r[f] for r in rows[p]])) for f in ("wall", "user", "sys", "rss_mb")} for p in policies}
    base = policies[0]
    for p in policies:
        m = med[p]
        print(f"median {p:9s}: wall {m['wall']:.1f} s ({m['wall'] / med[base]['wall']:.2f}x {base}), user "
              f"{m['user']:.1f} s, sys {m['sys']:.1f} s, peak RSS {m['rss_mb']:.0f} MB")
    same = all(same_curves(tmp / f"{base}-0", tmp / f"{p}-0") for p in policies[1:])
    print(f"curves.npz equal across allocator policies: {'yes' if same else 'NO'}")
    print(f"target: the default run <= 60 s: {med[base]['wall']:.1f} s with --allocator {base}: "
          f"{'MET' if med[base]['wall'] <= 60 else 'NOT met'}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
