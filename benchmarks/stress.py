"""Synthetic stress run: F KITTI-sized frames x 4 input networks x methods (issue 9, part 2).

Measures, for ``confbench.runner.run`` on one machine:

* wall time and tasks/s of a serial run of F frames (375 x 1242) x 4 ``files``
  inputs x every method except the CNN baselines, for F = 25, 50, 100, 200,
  each in a fresh results folder and a fresh process;
* the peak resident memory of that process (``getrusage(RUSAGE_SELF).ru_maxrss``
  and the peak of ``/proc/self/status`` VmRSS sampled every 50 ms by a thread,
  split into the task loop and ``summarize``), to show memory does not grow
  with the number of frames;
* the CNN baselines (ccnn, lgc, otb) on a subset (``--cnn-frames`` frames x 1
  input), from which the full-methods wall time is extrapolated;
* a ``--workers N`` process-pool run of a subset (``--parallel-frames`` x all
  inputs), whose per_frame.csv / summary.csv / curves.npz must equal the serial
  run's apart from the timing columns (time_ms, ms_per_mp, host).

Synthetic data (generated once, cached under ``--work``; see ``make_dataset``):
6 base scenes rendered by :func:`confbench.datasets.sample.render_scene` at
half size and upsampled x2 (GT x2), like ``benchmarks/scale.py``. Frame i uses
base scene i % 6: its left/right images and its 4 input networks' files are
HARD LINKS to the base scene's files; what differs per frame is the ground
truth, a KITTI-like sparse subsample of the base GT (no GT in the top 30 % of
rows, about 40 % of the remaining pixels kept, a deterministic random pattern
seeded by the frame index), written per frame as a KITTI uint16 PNG. The
inputs are GT + deterministic noise / outliers / holes of four strengths,
written as KITTI PNGs, with a right-view map (for lrc) and a 4-level
multi-scale stack (for sednet-head). Relative depth: confbench's ``simulated``
prior (:func:`confbench.reldepth.simulated.simulate_reldepth`, strength 0.5)
of each base scene's dense GT, computed once and cached as ``.npy`` files read
through the ``files`` provider (the ``simulated`` provider recomputes it in
every task, about 1.3 s at KITTI size on this machine, which would dominate).

    python benchmarks/stress.py                # full: ~20 min on 2 cores, writes results/stress/
    python benchmarks/stress.py --quick        # ~1 min smoke version (does not write results/stress/)
    python benchmarks/stress.py --frames 200 --inputs 4 --workers 2
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

N_BASES = 6
BASE_KINDS = ("planes", "sphere", "boxes")
DATA_VERSION = 2               # bump when the generator changes (invalidates the cache)
CNN_METHODS = ("ccnn", "lgc", "otb")
from confbench.results.compare import TIMING_COLUMNS  # noqa: E402

sys.path.insert(0, str(ROOT / "tests" / "helpers"))
from stress_data import HALF, NETWORKS, SHAPE, _upsample_scene, degrade, right_view_disparity, sparse_gt, stack_from  # noqa: E402,F401


def _link(src: Path, dst: Path) -> None:
    if dst.exists():
        dst.unlink()
    try:
        os.link(src, dst)
    except OSError:  # a file system without hard links
        shutil.copyfile(src, dst)


def make_dataset(root: Path, n_frames: int, n_inputs: int = 4, log=print) -> Path:
    """Create (or reuse) the synthetic dataset under ``root``; returns ``root``.

    Layout (``folder`` dataset, ``root/confbench-dataset.toml``)::

        bases/<b>/{left.png,right.png}            rendered base scenes b = 0..5
        bases/<b>/<net>/{disp.png,right.png,stack.npy}
        left/<id>.png, right/<id>.png             hard links to bases/<i % 6>/
        gt/<id>.png                               per-frame sparse GT (KITTI uint16 PNG)
        inputs/<net>/<id>.png                     hard links (KITTI PNG)
        inputs/<net>/right/<id>.png               right-view map (hard link)
        inputs/<net>/stack/<id>_stack.npy         (4, H, W) float32 stack (hard link)
        reldepth/<id>.npy                         simulated prior of the base's dense GT (hard link)

    Frame ids ``000000_10`` ... A marker ``stress-dataset.json`` records what was
    generated; frames already there are kept, so a larger ``n_frames`` only adds frames.
    """
    import cv2

    from confbench.datasets.sample import render_scene
    from confbench.io.png import read_kitti_png, write_kitti_png
    from confbench.reldepth.simulated import simulate_reldepth

    root = Path(root)
    if n_inputs > len(NETWORKS):
        raise SystemExit(f"--inputs at most {len(NETWORKS)}")
    nets = NETWORKS[:n_inputs]
    marker = root / "stress-dataset.json"
    info = json.loads(marker.read_text()) if marker.exists() else {}
    if info.get("version") != DATA_VERSION:
        shutil.rmtree(root, ignore_errors=True)
        info = {}
    have_frames = info.get("frames", 0) if info.get("inputs", 0) >= n_inputs else 0
    if have_frames >= n_frames:
        return root
    t0 = time.perf_counter()
    root.mkdir(parents=True, exist_ok=True)
    for b in range(N_BASES):
        bdir = root / "bases" / str(b)
        if (bdir / "reldepth.npy").exists() and all((bdir / n["name"] / "stack.npy").exists() for n in nets):
            continue
        bdir.mkdir(parents=True, exist_ok=True)
        sc = _upsample_scene(render_scene(BASE_KINDS[b % 3], seed=300 + b, shape=HALF))
        for v in ("left", "right"):
            cv2.imwrite(str(bdir / f"{v}.png"), cv2.cvtColor(sc[v], cv2.COLOR_RGB2BGR))
        np.save(bdir / "gt.npy", sc["gt"])
        np.save(bdir / "reldepth.npy", simulate_reldepth(sc["gt"], 0.5, 0, key=f"stress/base{b}"))
        gt_r = right_view_disparity(sc["gt"])
        for j, net in enumerate(nets):
            rng = np.random.default_rng([77, b, j])
            nd = bdir / net["name"]
            nd.mkdir(exist_ok=True)
            d = degrade(sc["gt"], net, rng)
            write_kitti_png(nd / "disp.png", d)
            write_kitti_png(nd / "right.png", degrade(gt_r, net, rng))
            np.save(nd / "stack.npy", stack_from(read_kitti_png(nd / "disp.png")))
    for sub in ["left", "right", "gt", "reldepth"] + [f"inputs/{n['name']}/{s}" for n in nets for s in ("right", "stack")]:
        (root / sub).mkdir(parents=True, exist_ok=True)
    base_gt = {b: np.load(root / "bases" / str(b) / "gt.npy") for b in range(N_BASES)}
    for i in range(n_frames):
        fid, b = f"{i:06d}_10", i % N_BASES
        bdir = root / "bases" / str(b)
        if (root / "gt" / f"{fid}.png").exists() and i < have_frames:
            continue
        _link(bdir / "left.png", root / "left" / f"{fid}.png")
        _link(bdir / "right.png", root / "right" / f"{fid}.png")
        _link(bdir / "reldepth.npy", root / "reldepth" / f"{fid}.npy")
        for net in nets:
            nd, idir = bdir / net["name"], root / "inputs" / net["name"]
            _link(nd / "disp.png", idir / f"{fid}.png")
            _link(nd / "right.png", idir / "right" / f"{fid}.png")
            _link(nd / "stack.npy", idir / "stack" / f"{fid}_stack.npy")
        write_kitti_png(root / "gt" / f"{fid}.png", sparse_gt(base_gt[b], i))
    ndisp = 16 * int(np.ceil((max(float(np.nanmax(g)) for g in base_gt.values()) + 1) / 16))
    (root / "confbench-dataset.toml").write_text(
        'left = "left/{id}.png"\nright = "right/{id}.png"\ngt = "gt/{id}.png"\n'
        f'gt_fmt = "kitti"\nndisp = {ndisp}\n')
    marker.write_text(json.dumps({"version": DATA_VERSION, "frames": n_frames, "inputs": n_inputs,
                                  "shape": SHAPE, "bases": N_BASES}))
    if log:
        log(f"dataset: {n_frames} frames x {n_inputs} inputs under {root} ({time.perf_counter() - t0:.1f} s)")
    return root


def input_specs(root: Path, n_inputs: int) -> List[dict]:
    return [{"name": n["name"], "type": "files", "root": str(root / "inputs" / n["name"]),
             "right_root": str(root / "inputs" / n["name"] / "right"),
             "stack_root": str(root / "inputs" / n["name"] / "stack")} for n in NETWORKS[:n_inputs]]


# --------------------------------------------------------------------------- measuring one run (child process)


from confbench.memory import RSSSampler, maxrss_mb, vmrss_mb  # noqa: E402


class PhaseExecutor:
    """Wraps an executor: records VmRSS and the time after every finished task, and switches the
    sampler to the 'summarize' phase when the last task has been written."""

    def __init__(self, inner, sampler: RSSSampler):
        self.inner, self.sampler = inner, sampler
        self.rss_after: List[float] = []
        self.t_after: List[float] = []
        self.t_first = self.t_last = None

    def map_unordered(self, fn, tasks):
        self.sampler.set_phase("tasks")
        self.t_first = time.perf_counter()
        for item in self.inner.map_unordered(fn, tasks):
            yield item   # the runner writes the task, then asks for the next one
            self.rss_after.append(vmrss_mb())
            self.t_after.append(time.perf_counter())
        self.t_last = time.perf_counter()
        self.sampler.set_phase("summarize")

    def describe(self):
        return self.inner.describe()


def child_run(spec: dict) -> dict:
    """One measured ``runner.run`` (or ``results.summarize`` only) in this process; returns figures."""
    import confbench.results as results
    import confbench.run as runner
    from confbench.config import DatasetSpec, MethodSpec, RunConfig
    from confbench.executors import ProcessExecutor, SerialExecutor

    res = {"spec": spec, "load_before": os.getloadavg()}
    with RSSSampler() as sampler:
        if spec.get("summarize_only"):
            sampler.set_phase("summarize")
            t0 = time.perf_counter()
            results.summarize(spec["out"])
            res["summarize_s"] = time.perf_counter() - t0
        else:
            data = Path(spec["data"])
            cfg = RunConfig(datasets=[DatasetSpec(name="folder", root=str(data), label="stress", limit=spec["frames"])],
                            inputs=input_specs(data, spec["inputs"]),
                            methods=[MethodSpec(m) for m in spec["methods"]],
                            reldepth={"type": "files", "root": str(data / "reldepth")},
                            warmup=1, repeats=1, save_maps=0)
            inner = ProcessExecutor(spec["workers"]) if spec.get("workers", 1) > 1 else SerialExecutor()
            ex = PhaseExecutor(inner, sampler)
            t0 = time.perf_counter()
            runner.run(cfg, spec["out"], executor=ex, progress=False, log=None)
            t_end = time.perf_counter()
            n = len(ex.rss_after)
            res.update(wall_s=t_end - t0, n_tasks=n, tasks_s=(ex.t_last - ex.t_first) if n else 0.0,
                       plan_s=(ex.t_first - t0) if n else 0.0, summarize_s=(t_end - ex.t_last) if n else 0.0)
            r = np.asarray(ex.rss_after)
            if n >= 8:   # growth of the driver's RSS over the second half of the task loop
                h = n // 2
                slope = np.polyfit(np.arange(h, n), r[h:], 1)[0]
                res["rss_slope_mb_per_100_tasks"] = float(slope * 100)
            res["rss_after_task_mb"] = [float(x) for x in r[:: max(1, n // 50)]]
            if n >= 2:   # steady per-task wall time: median interval between finished tasks (no warm-up)
                res["median_task_interval_s"] = float(np.median(np.diff(ex.t_after)))
    res["vmrss_peak_mb"] = {k: round(v, 1) for k, v in sampler.peaks.items()}
    res["ru_maxrss_mb"] = maxrss_mb()
    res["ru_maxrss_children_mb"] = maxrss_mb(resource.RUSAGE_CHILDREN)
    res["load_after"] = os.getloadavg()
    return res


def measured(spec: dict, log=print) -> dict:
    """Run ``child_run(spec)`` in a fresh Python process (so ru_maxrss is this run's own peak)."""
    env = dict(os.environ, PYTHONHASHSEED="0")
    p = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", json.dumps(spec)],
                       capture_output=True, text=True, env=env)
    if p.returncode != 0:
        raise SystemExit(f"child run failed ({spec.get('name')}):\n{p.stderr[-4000:]}")
    res = json.loads(p.stdout.strip().splitlines()[-1])
    if log:
        pk = res["vmrss_peak_mb"]
        log(f"  {spec['name']:<28} wall {res.get('wall_s', res.get('summarize_s', 0)):7.1f} s  "
            f"tasks {res.get('n_tasks', '-')!s:>4}  summarize {res.get('summarize_s', 0):6.1f} s  "
            f"peak RSS {res['ru_maxrss_mb']:7.1f} MiB (tasks {pk.get('tasks', 0):.0f}, summarize {pk.get('summarize', 0):.0f})"
            f"  load {res['load_after'][0]:.1f}")
    return res


# --------------------------------------------------------------------------- comparing folders


from confbench.results.compare import compare_folders  # noqa: E402


# --------------------------------------------------------------------------- the benchmark


def all_non_cnn_methods() -> List[str]:
    """What ``methods = "auto"`` runs, minus the CNN baselines (in the runner's order)."""
    from confbench.config import RunConfig
    from confbench.run import resolve_methods

    specs = resolve_methods(RunConfig(datasets=[], inputs=[], methods=[], methods_auto=True))
    return [m.name for m in specs if m.name not in CNN_METHODS]


def machine() -> dict:
    from confbench.timing import cpu_model

    mem = 0
    try:
        with open("/proc/meminfo") as f:
            mem = int(f.readline().split()[1]) / 2 ** 20
    except OSError:
        pass
    from confbench.allocator import record

    return {"cpu": cpu_model(), "cores": os.cpu_count(), "ram_gib": round(mem, 1), "python": sys.version.split()[0],
            "date": time.strftime("%Y-%m-%d %H:%M %Z"), "load_at_start": os.getloadavg(),
            "allocator": record("reuse")}   # the executors' default policy, in force in every run below


def without_work_dir(obj, work: Path):
    """``obj`` (the run record) with this machine's ``--work`` folder written ``<work>`` in every
    string (committed results name no absolute path of the machine that made them)."""
    if isinstance(obj, dict):
        return {k: without_work_dir(v, work) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [without_work_dir(v, work) for v in obj]
    return obj.replace(str(work), "<work>") if isinstance(obj, str) else obj


def git_rev() -> Optional[str]:
    from confbench.run import git_revision

    return git_revision()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=200, help="largest F of the memory sweep (default 200)")
    ap.add_argument("--sweep", default="25,50,100,200", help="the F values (each <= --frames)")
    ap.add_argument("--inputs", type=int, default=4, help="input networks (1..4)")
    ap.add_argument("--workers", type=int, default=2, help="process-pool workers of the parallel check")
    ap.add_argument("--sweep-methods", default="light",
                    help="methods of the F sweep: 'light' (the non-CNN methods under ~0.1 s per KITTI frame), "
                         "'all' (every non-CNN method) or a comma list")
    ap.add_argument("--full-frames", type=int, default=10,
                    help="frames (x all inputs) of the run with every non-CNN method (default 10)")
    ap.add_argument("--parallel-frames", type=int, default=10,
                    help="frames (x all inputs, every non-CNN method) of the serial-vs-parallel check")
    ap.add_argument("--cnn-frames", type=int, default=6, help="frames (x 1 input) of the CNN-baseline run")
    ap.add_argument("--work", default=None, help="data and run folders (default $TMPDIR/confbench-stress)")
    ap.add_argument("--results", default=str(ROOT / "results" / "stress"), help="where README.md and raw figures go")
    ap.add_argument("--keep", action="store_true", help="keep the run folders (they take GBs at F=200)")
    ap.add_argument("--quick", action="store_true", help="~1 minute smoke version; writes into <work>/quick-results")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--report-only", action="store_true", help="rewrite README.md from <results>/stress.json")
    args = ap.parse_args(argv)
    if args.report_only:
        info = json.loads((Path(args.results) / "stress.json").read_text())
        write_tables(info, Path(args.results), info["runs"][max((k for k in info["runs"] if k.startswith("sweep-F")
                                                                   and k[7:].isdigit()), key=lambda k: int(k[7:]))]["spec"]["frames"])
        return 0
    if args.child:
        print(json.dumps(child_run(json.loads(args.child))))
        return 0

    import tempfile

    work = Path(args.work or Path(tempfile.gettempdir()) / "confbench-stress")
    results = Path(args.results)
    if args.quick:
        args.frames, args.sweep, args.full_frames, args.parallel_frames, args.cnn_frames = 4, "2,4", 2, 2, 2
        args.inputs = 1
        results = work / "quick-results"
    sweep = sorted({int(x) for x in args.sweep.split(",") if x.strip()})
    if not sweep or max(sweep) > args.frames:
        raise SystemExit(f"--sweep {args.sweep}: every F must be in 1..--frames ({args.frames})")
    non_cnn = all_non_cnn_methods()
    if args.sweep_methods == "light":
        sweep_methods = [m for m in ("db", "dlb", "rng", "ucd", "lrc", "dvm", "var", "ds") if m in non_cnn]
    elif args.sweep_methods == "all":
        sweep_methods = non_cnn
    else:
        sweep_methods = [m.strip() for m in args.sweep_methods.split(",") if m.strip()]
    n_frames_needed = max(sweep + [args.full_frames, args.parallel_frames, args.cnn_frames])
    info = {"machine": machine(), "git": git_rev(), "argv": sys.argv[1:], "shape": SHAPE,
            "inputs": [n["name"] for n in NETWORKS[: args.inputs]], "networks": NETWORKS[: args.inputs],
            "sweep_methods": sweep_methods, "non_cnn_methods": non_cnn, "cnn_methods": list(CNN_METHODS),
            "runs": {}}
    print(f"machine: {info['machine']}")
    t_all = time.perf_counter()
    t0 = time.perf_counter()
    data = make_dataset(work / "data", n_frames_needed, args.inputs)
    info["dataset_s"] = time.perf_counter() - t0
    runs_dir = work / "runs"
    results_raw = results / "raw"
    results.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(results_raw, ignore_errors=True)

    import pandas as pd

    def run_one(name, frames, methods, inputs=args.inputs, workers=1, keep_for_compare=False):
        out = runs_dir / name
        shutil.rmtree(out, ignore_errors=True)
        spec = {"name": name, "data": str(data), "out": str(out), "frames": frames, "inputs": inputs,
                "methods": list(methods), "workers": workers}
        res = measured(spec)
        res["disk_mb"] = sum(f.stat().st_size for f in out.rglob("*") if f.is_file()) / 2 ** 20
        res["methods_ms"] = method_costs(out)
        sm = pd.read_csv(out / "summary.csv")
        res["largest_curve_pixels"] = int(sm.n_pixels.max())
        keep = results_raw / name
        keep.mkdir(parents=True, exist_ok=True)
        for fn in ("summary.csv",) + (("per_frame.csv",) if frames * inputs <= 100 else ()):
            shutil.copyfile(out / fn, keep / fn)
        info["runs"][name] = res
        (results / "stress.partial.json").write_text(json.dumps(info, indent=1, default=str))
        return out

    print(f"\n[1] memory sweep: F in {sweep} x {args.inputs} inputs x {len(sweep_methods)} methods "
          f"({','.join(sweep_methods)}), serial")
    sweep_out = {}
    for F in sweep:
        sweep_out[F] = run_one(f"sweep-F{F}", F, sweep_methods)
    for F in sweep:
        if not args.keep and F != min(sweep):
            shutil.rmtree(sweep_out[F], ignore_errors=True)

    print(f"\n[2] every non-CNN method ({len(non_cnn)}): {args.full_frames} frames x {args.inputs} inputs, serial")
    full = run_one("all-non-cnn-serial", args.full_frames, non_cnn)
    print(f"\n[3] the same with a {args.workers}-process pool ({args.parallel_frames} frames)")
    ser = full
    if args.parallel_frames != args.full_frames:
        ser = run_one(f"all-non-cnn-serial-F{args.parallel_frames}", args.parallel_frames, non_cnn)
    par = run_one(f"all-non-cnn-processes{args.workers}", args.parallel_frames, non_cnn, workers=args.workers)
    info["parallel_check"] = {"serial": ser.name, "parallel": par.name, **compare_folders(ser, par)}
    print(f"  parallel == serial (timing columns aside): {info['parallel_check']['identical']}  "
          f"{json.dumps({k: v for k, v in info['parallel_check'].items() if isinstance(v, dict)})}")
    # the sweep's smallest folder again in parallel: light methods, every input (cheap)
    F0 = min(sweep)
    par0 = run_one(f"sweep-F{F0}-processes{args.workers}", F0, sweep_methods, workers=args.workers)
    info["parallel_check_sweep"] = {"serial": sweep_out[F0].name, "parallel": par0.name,
                                    **compare_folders(sweep_out[F0], par0)}
    print(f"  sweep F={F0} parallel == serial: {info['parallel_check_sweep']['identical']}")

    print(f"\n[4] CNN baselines {','.join(CNN_METHODS)}: {args.cnn_frames} frames x 1 input, serial")
    run_one("cnn", args.cnn_frames, CNN_METHODS, inputs=1)
    info["total_s"] = time.perf_counter() - t_all
    if not args.keep:
        for name in list(info["runs"]):
            shutil.rmtree(runs_dir / name, ignore_errors=True)
    results.mkdir(parents=True, exist_ok=True)
    info = without_work_dir(info, work)
    (results / "stress.json").write_text(json.dumps(info, indent=1, default=str))
    (results / "stress.partial.json").unlink(missing_ok=True)
    write_tables(info, results, args.frames)
    print(f"\nwrote {results}/README.md, stress.json, sweep.csv, runs.csv ({info['total_s'] / 60:.1f} min)")
    return 0


def method_costs(out: Path) -> dict:
    """Per method of a results folder: median / mean time_ms of the ok rows and the status counts."""
    import pandas as pd

    pf = pd.read_csv(out / "per_frame.csv", keep_default_na=False, na_values=[""])
    res = {}
    for m, g in pf[pf.method != "optimal"].groupby("method", sort=False):
        ok = g[g.status == "ok"]
        res[m] = {"median_ms": float(ok.time_ms.median()) if len(ok) else None,
                  "mean_ms": float(ok.time_ms.mean()) if len(ok) else None,
                  "n_ok": int(len(ok)), "status": {k: int(v) for k, v in g.status.value_counts().items()}}
    return res


# --------------------------------------------------------------------------- the report


def _row(cells) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _table(header, rows) -> List[str]:
    return [_row(header), _row(["---"] * len(header))] + [_row(r) for r in rows]


def flatness(peaks: Dict[int, float]) -> dict:
    """Spread of peak RSS over F: max - min (MiB), relative to the smallest F's peak, and the slope
    of a least-squares line through (F, peak) in MiB per 100 frames."""
    Fs = sorted(peaks)
    v = np.array([peaks[f] for f in Fs])
    slope = float(np.polyfit(Fs, v, 1)[0] * 100) if len(Fs) > 1 else 0.0
    spread = float(v.max() - v.min())
    return {"spread_mb": spread, "rel": spread / float(v[0]), "slope_mb_per_100_frames": slope}


def extrapolate(info: dict, F: int) -> dict:
    """Serial wall time of F frames x all inputs x every method (CNN ones included), from the
    measured per-task costs; see the README for the formula."""
    n_in = len(info["inputs"])
    full = info["runs"]["all-non-cnn-serial"]
    cnn = info["runs"]["cnn"]
    per_task_full = full.get("median_task_interval_s", full["tasks_s"] / full["n_tasks"])
    per_task_cnn = cnn.get("median_task_interval_s", cnn["tasks_s"] / cnn["n_tasks"])
    sweep_max = info["runs"][f"sweep-F{max(int(k.split('F')[1]) for k in info['runs'] if k.startswith('sweep-F') and k[7:].isdigit())}"]
    n_tasks = F * n_in
    # summarize: one pooled curve per (input, method); scale the sweep's measured summarize time
    n_curves_sweep = len(info["sweep_methods"]) + 1
    n_curves_all = len(info["non_cnn_methods"]) + len(info["cnn_methods"]) + 1
    F_sweep = sweep_max["spec"]["frames"]
    summ = sweep_max["summarize_s"] * (n_curves_all / n_curves_sweep) * (F / F_sweep)
    return {"F": F, "tasks": n_tasks, "per_task_non_cnn_s": per_task_full, "per_task_cnn_s": per_task_cnn,
            "non_cnn_tasks_s": per_task_full * n_tasks, "cnn_tasks_s": per_task_cnn * n_tasks,
            "summarize_s": summ, "total_s": per_task_full * n_tasks + per_task_cnn * n_tasks + summ}


def write_tables(info: dict, results: Path, F_max: int) -> None:
    runs = info["runs"]
    sweep = sorted(int(k.split("F")[1]) for k in runs if k.startswith("sweep-F") and k[7:].isdigit())
    n_in = len(info["inputs"])
    # raw CSVs
    rows = []
    for F in sweep:
        r = runs[f"sweep-F{F}"]
        pk = r["vmrss_peak_mb"]
        rows.append({"F": F, "tasks": r["n_tasks"], "wall_s": r["wall_s"], "tasks_per_s": r["n_tasks"] / r["tasks_s"],
                     "task_loop_s": r["tasks_s"], "summarize_s": r["summarize_s"], "peak_rss_mb": r["ru_maxrss_mb"],
                     "vmrss_peak_tasks_mb": pk.get("tasks"), "vmrss_peak_summarize_mb": pk.get("summarize"),
                     "rss_slope_mb_per_100_tasks": r.get("rss_slope_mb_per_100_tasks"),
                     "disk_mb": r["disk_mb"], "largest_curve_pixels": r["largest_curve_pixels"]})
    import pandas as pd

    pd.DataFrame(rows).to_csv(results / "sweep.csv", index=False, float_format="%.3f")
    rr = []
    for name, r in runs.items():
        rr.append({"run": name, "frames": r["spec"].get("frames"), "inputs": r["spec"].get("inputs"),
                   "methods": len(r["spec"].get("methods", [])), "workers": r["spec"].get("workers", 1),
                   "tasks": r.get("n_tasks"), "wall_s": r.get("wall_s"), "task_loop_s": r.get("tasks_s"),
                   "summarize_s": r.get("summarize_s"), "peak_rss_mb": r["ru_maxrss_mb"],
                   "peak_rss_children_mb": r["ru_maxrss_children_mb"], "load_after_1min": r["load_after"][0]})
    pd.DataFrame(rr).to_csv(results / "runs.csv", index=False, float_format="%.3f")
    mrows = []
    for name in ("all-non-cnn-serial", "cnn"):
        for m, c in runs[name]["methods_ms"].items():
            mrows.append({"run": name, "method": m, **{k: c[k] for k in ("median_ms", "mean_ms", "n_ok")},
                          "status": json.dumps(c["status"])})
    pd.DataFrame(mrows).to_csv(results / "method_ms.csv", index=False, float_format="%.2f")

    fl = flatness({F: runs[f"sweep-F{F}"]["ru_maxrss_mb"] for F in sweep})
    info["flatness"] = fl
    ext = extrapolate(info, F_max)
    info["extrapolation"] = ext
    (results / "stress.json").write_text(json.dumps(info, indent=1, default=str))
    m = info["machine"]
    full, par, cnn = runs["all-non-cnn-serial"], runs[info["parallel_check"]["parallel"]], runs["cnn"]
    ser = runs[info["parallel_check"]["serial"]]
    L = ["# Stress run: synthetic KITTI-sized frames x inputs x methods through `confbench run`", "",
         "The store at SceneFlow scale (bytes per pixel per method, summarize serially and on Dask): "
         "[store.md](store.md).", "",
         f"Generated by `python benchmarks/stress.py {' '.join(info['argv'])}` on {m['date']} "
         f"(git {info['git']}); total {info['total_s'] / 60:.1f} min. Raw figures: `stress.json` (everything), "
         "`sweep.csv`, `runs.csv`, `method_ms.csv`, `raw/<run>/summary.csv` (+ `per_frame.csv` for the small runs).", "",
         "## Machine", "",
         f"{m['cpu']}, {m['cores']} cores, {m['ram_gib']} GiB RAM, Python {m['python']} (per-run readings of "
         "/proc/loadavg: `runs.csv`)." + (f" Allocator policy of every run: {m['allocator']['policy']} "
                                          f"({m['allocator']['allocator']}; `--allocator`, confbench/allocator.py)."
                                          if "allocator" in m else ""), "",
         "## What was run", "",
         f"* Data: {F_max} synthetic frames of {SHAPE[0]} x {SHAPE[1]} in the `folder` layout, made from {N_BASES} "
         "base scenes (`render_scene` at half size, upsampled x2, GT x2). Frame i uses base i % 6: its images, "
         "its input files and its relative depth are **hard links** to the base's; its GT is a per-frame "
         "KITTI-like sparse subsample of the base GT (none in the top 30 % of rows, ~40 % of the rest, "
         "random pattern seeded by i; ~28 % of the pixels), KITTI uint16 PNG.",
         f"* Inputs ({n_in}, `files`, KITTI PNG, each with a right-view map and a 4-level stack): "
         + "; ".join(f"`{n['name']}` = GT + N(0, {n['sigma']}) px, {n['outliers']:.0%} outliers of up to "
                     f"±{n['amp']:g} px, {n['holes']:.0%} blob holes, {n['blur']} px edge fattening"
                     for n in info["networks"]) + ".",
         "* Relative depth: confbench's simulated prior (`simulate_reldepth`, strength 0.5) of each base's "
         "dense GT, cached once as `.npy` and read by the `files` provider.",
         f"* Protocol `default` (pooled, exact ties); timing warm-up 1, repeats 1; serial = "
         f"`SerialExecutor`, parallel = `ProcessExecutor({info['runs'][info['parallel_check']['parallel']]['spec']['workers']})`.",
         f"* **[1] memory sweep**, serial, fresh folder and fresh process per F: F in {sweep} x {n_in} inputs x "
         f"{len(info['sweep_methods'])} methods (`{','.join(info['sweep_methods'])}`: the non-CNN methods "
         "under ~0.1 s per KITTI frame).",
         f"* **[2]** every non-CNN method ({len(info['non_cnn_methods'])}: `{','.join(info['non_cnn_methods'])}`) "
         f"on {full['spec']['frames']} frames x {n_in} inputs, serial.",
         f"* **[3]** the same on {par['spec']['frames']} frames x {n_in} inputs with the process pool, compared "
         f"with the serial run; and the sweep's F={sweep[0]} folder again in parallel.",
         f"* **[4]** the CNN baselines (`{','.join(info['cnn_methods'])}`) on {cnn['spec']['frames']} frames x 1 input.",
         f"* Not run at full scale (extrapolated below): every non-CNN method on {F_max} x {n_in}, and the CNN "
         f"baselines on {F_max} x {n_in} (on this machine they would take "
         f"{(ext['non_cnn_tasks_s'] + ext['cnn_tasks_s']) / 3600:.1f} h serially).", "",
         "## [1] Peak memory vs number of frames", ""]
    L += _table(["F", "tasks", "wall s", "tasks/s", "task loop s", "summarize s", "peak RSS MiB (ru_maxrss)",
                 "VmRSS peak, tasks", "VmRSS peak, summarize", "RSS slope, MiB/100 tasks",
                 "largest curve's pixels", "run folder MiB"],
                [[r["F"], r["tasks"], f"{r['wall_s']:.1f}", f"{r['tasks_per_s']:.2f}", f"{r['task_loop_s']:.1f}",
                  f"{r['summarize_s']:.1f}", f"{r['peak_rss_mb']:.0f}", f"{r['vmrss_peak_tasks_mb']:.0f}",
                  f"{r['vmrss_peak_summarize_mb']:.0f}",
                  "" if r["rss_slope_mb_per_100_tasks"] is None else f"{r['rss_slope_mb_per_100_tasks']:+.1f}",
                  r["largest_curve_pixels"], f"{r['disk_mb']:.0f}"] for r in rows])
    verdict = "flat" if fl["spread_mb"] <= max(50.0, 0.10 * min(r["peak_rss_mb"] for r in rows)) else "NOT flat"
    fl_tasks = flatness({r["F"]: r["vmrss_peak_tasks_mb"] for r in rows})
    fl_summ = flatness({r["F"]: r["vmrss_peak_summarize_mb"] for r in rows})
    per_task_kb = fl_summ["slope_mb_per_100_frames"] / (100 * n_in) * 1024
    L += ["", f"Peak RSS over F = {', '.join(map(str, sweep))}: spread {fl['spread_mb']:.0f} MiB "
          f"({fl['rel']:.1%} of the F={sweep[0]} peak), least-squares slope {fl['slope_mb_per_100_frames']:+.1f} MiB "
          "per 100 frames; flat = spread <= max(50 MiB, 10 % of the smallest peak): "
          f"**{verdict}**. By phase: the task loop's VmRSS peak spreads {fl_tasks['spread_mb']:.0f} MiB (slope "
          f"{fl_tasks['slope_mb_per_100_frames']:+.1f} MiB per 100 frames), `summarize`'s "
          f"{fl_summ['spread_mb']:.0f} MiB (slope {fl_summ['slope_mb_per_100_frames']:+.1f} MiB per 100 frames, "
          f"~{per_task_kb:.0f} KiB per task); summarize streams the stored payloads one frame at a time "
          "(docs/store.md).", ""]
    L += ["## [2]-[4] Runs with every method", ""]
    L += _table(["run", "frames x inputs", "methods", "workers", "tasks", "wall s", "task loop s", "s per task",
                 "tasks/s", "summarize s", "peak RSS MiB (driver)", "peak RSS MiB (largest worker)"],
                [[n, f"{r['spec']['frames']} x {r['spec']['inputs']}", len(r["spec"]["methods"]),
                  r["spec"].get("workers", 1), r["n_tasks"], f"{r['wall_s']:.1f}", f"{r['tasks_s']:.1f}",
                  f"{r['tasks_s'] / r['n_tasks']:.2f}", f"{r['n_tasks'] / r['tasks_s']:.3f}",
                  f"{r['summarize_s']:.1f}", f"{r['ru_maxrss_mb']:.0f}",
                  f"{r['ru_maxrss_children_mb']:.0f}" if r["spec"].get("workers", 1) > 1 else "-"]
                 for n, r in runs.items()])
    L += ["", f"The CNN run's peak RSS ({cnn['ru_maxrss_mb']:.0f} MiB, against {full['ru_maxrss_mb']:.0f} MiB "
          "for every other method) comes from the ONNX baselines at 375 x 1242 (onnxruntime's activations); the "
          "parallel runs' driver stays small because the methods run in the workers."]
    pc, pcs = info["parallel_check"], info["parallel_check_sweep"]

    def _pc(p):
        return ", ".join(f"{k}: {'identical' if v['identical'] else 'DIFFERENT'}"
                         + (f" ({v['rows']} rows x {v['columns_compared']} columns)" if "rows" in v else
                            f" ({v['keys']} arrays, bit for bit)") for k, v in p.items() if isinstance(v, dict))

    L += ["", "## Parallel == serial", "",
          f"`{pc['serial']}` vs `{pc['parallel']}` (every non-CNN method): {_pc(pc)}. "
          f"`{pcs['serial']}` vs `{pcs['parallel']}`: {_pc(pcs)}. Compared with pandas after dropping "
          f"{', '.join(TIMING_COLUMNS)} (summary.csv: ms_per_mp); curves.npz with `np.array_equal`. "
          f"Speed-up of the task loop: {ser['tasks_s'] / par['tasks_s']:.2f}x with {par['spec']['workers']} workers.", "",
          "## Per-method cost (median ms per KITTI frame, from per_frame.csv time_ms)", ""]
    mc = {**runs["all-non-cnn-serial"]["methods_ms"], **runs["cnn"]["methods_ms"]}
    L += _table(["method", "median ms", "ok rows"],
                [[k, f"{v['median_ms']:.1f}" if v["median_ms"] is not None else "-", v["n_ok"]] for k, v in mc.items()])
    L += ["", f"## Extrapolated: every method (CNN baselines included), {F_max} frames x {n_in} inputs, serial", "",
          f"wall = tasks x (s per task of [2]) + tasks x (s per task of [4]) + summarize, with summarize scaled "
          f"from the F={sweep[-1]} sweep run by (curves x frames); s per task = the median interval between "
          "consecutive finished tasks (the first task, which includes the warm-up calls, does not count). "
          f"Per task: {ext['per_task_non_cnn_s']:.2f} s "
          f"(non-CNN methods, incl. loading and metrics) + {ext['per_task_cnn_s']:.2f} s (ccnn+lgc+otb). "
          f"{ext['tasks']} tasks: {ext['non_cnn_tasks_s'] / 60:.0f} min + {ext['cnn_tasks_s'] / 60:.0f} min + "
          f"{ext['summarize_s'] / 60:.1f} min summarize = **{ext['total_s'] / 3600:.1f} h** serially on this "
          f"machine (~{ext['total_s'] / 3600 / 2:.1f} h on 2 idle cores with 2 workers, assuming the measured "
          "per-task cost). Extrapolated, not measured: it assumes the per-task cost does not depend on F, which "
          "the sweep's constant tasks/s supports for the light methods.", ""]
    (results / "README.md").write_text("\n".join(L) + "\n")

if __name__ == "__main__":
    raise SystemExit(main())
