"""confbench command line: subcommands only; expected failures become one-line errors (exit 1).

    confbench run [--dataset sample] [--inputs sgbm,bm] [--methods ...] [--out DIR]
    confbench table RUN [--compare-paper]
    confbench plot RUN
    confbench methods
    confbench datasets [check --dataset X --root R]
    confbench models [list | fetch NAME]
    confbench predict --onnx MODEL --dataset X --root R --out DIR
    confbench prior-sweep [--dataset sample] [--strengths 0,0.25,...]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import List, Optional

from .errors import ConfbenchError, ConfigError


def _csv(s: Optional[str]) -> List[str]:
    return [x.strip() for x in s.split(",") if x.strip()] if s else []


def _parse_value(v: str):
    try:
        return json.loads(v)
    except ValueError:
        return v


# ----------------------------------------------------------------------------- run


def _add_run_args(p: argparse.ArgumentParser, sweep: bool = False) -> None:
    g = p.add_argument_group("what to evaluate")
    g.add_argument("--config", help="TOML run configuration (see docs); flags below override its protocol/out")
    g.add_argument("--dataset", default=None, help="dataset name(s), comma-separated (default: sample)")
    g.add_argument("--root", default=None, help="dataset root folder (one dataset)")
    g.add_argument("--split", default=None, help="dataset split (e.g. training, Q, H)")
    g.add_argument("--frames", default=None, help="comma-separated frame ids to evaluate")
    g.add_argument("--limit", type=int, default=None, help="evaluate only the first N frames")
    g.add_argument("--inputs", default=None, help="built-in input disparity sources, comma-separated (default: sgbm,bm)")
    g.add_argument("--pred", action="append", default=[], metavar="NAME=DIR",
                   help="a folder of predicted disparities to evaluate as input NAME (repeatable)")
    g.add_argument("--pred-format", default="auto", help="format of --pred files: auto, pfm, kitti, png, npy")
    g.add_argument("--pred-scale", type=float, default=1.0, help="value per pixel of disparity for --pred-format png")
    g.add_argument("--pred-invalid", type=float, default=None, help="raw value marking invalid pixels in --pred files")
    g.add_argument("--negate", action="store_true", help="--pred maps store negative disparity (RAFT-style)")
    if not sweep:
        g.add_argument("--methods", default=None, help="confidence methods, comma-separated (default: every method whose inputs are available)")
        g.add_argument("--param", action="append", default=[], metavar="METHOD.KEY=VALUE",
                       help="set a method parameter, e.g. ddcv.sigma=3 (repeatable)")
        g.add_argument("--reldepth", default="auto",
                       help="relative-depth prior: auto | simulated | none | files:DIR | onnx:MODEL | tflite:MODEL | a models-registry name")
    g.add_argument("--reldepth-orientation", default=None, choices=["closer", "farther"],
                   help="for files:/onnx:/tflite: priors: larger = closer (inverse depth) or larger = farther "
                        "(depth); default: the model's registered convention (PyDNet++: farther), files: closer")
    g.add_argument("--skip-missing", action="store_true", help="evaluate complete frames only, counting and reporting the rest")
    pr = p.add_argument_group("protocol")
    pr.add_argument("--protocol", default=None, help="preset: default, sednet, poggi")
    pr.add_argument("--pooling", choices=["pooled", "per-image"], default=None)
    pr.add_argument("--ties", choices=["exact", "sort"], default=None)
    pr.add_argument("--mask", choices=["all", "noc"], default=None)
    pr.add_argument("--max-disp", type=float, default=None)
    pr.add_argument("--holes", choices=["intersect", "fill"], default=None)
    pr.add_argument("--metric", choices=["epe", "bad"], default=None)
    pr.add_argument("--density-steps", type=int, default=None)
    ex = p.add_argument_group("execution")
    ex.add_argument("--out", default=None, help="results folder (default: confbench-runs/<datasets>-<config hash>)")
    ex.add_argument("--force", action="store_true", help="start over in an existing folder holding a different run")
    ex.add_argument("--executor", choices=["serial", "processes", "dask"], default="serial")
    ex.add_argument("--workers", type=int, default=None, help="workers for --executor processes/dask (setting it alone implies processes)")
    ex.add_argument("--threads-per-worker", type=int, default=1)
    ex.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://HOST:8786")
    ex.add_argument("--repeats", type=int, default=None, help="timed repeats per method and frame (default 1)")
    ex.add_argument("--warmup", type=int, default=None, help="untimed warm-up calls per method and process (default 1)")
    ex.add_argument("--cache-dir", default=None, help="where computed inputs/priors are cached (default: <out>/cache)")
    ex.add_argument("--no-plots", action="store_true")
    ex.add_argument("--compare-paper", action="store_true", help="print the paper's published figures beside the tables")
    ex.add_argument("--quiet", action="store_true", help="no progress bar")


def _reldepth_spec(text: str, orientation: str):
    if text in ("auto", "simulated", "none"):
        return text
    if ":" in text:
        kind, path = text.split(":", 1)
        if kind in ("files", "onnx", "tflite"):
            key = "root" if kind == "files" else "model"
            spec = {"type": kind, key: str(Path(path).expanduser().resolve()) if kind == "files" or Path(path).exists() else path}
            if orientation:
                spec["orientation"] = orientation
            return spec
        if kind == "simulated":
            return {"type": "simulated", "strength": float(path)}
    return {"type": "model", "model": text}


def _protocol_from_args(args, base):
    over = {}
    for a, k in (("pooling", "pooling"), ("ties", "ties"), ("mask", "mask"), ("max_disp", "max_disp"),
                 ("holes", "holes"), ("metric", "metric"), ("density_steps", "density_steps")):
        v = getattr(args, a, None)
        if v is not None:
            over[k] = v
    name = args.protocol or (base if isinstance(base, str) else None)
    if isinstance(base, dict) and not args.protocol:
        return {**base, **over}
    if over:
        return {"base": name or "default", **over}
    return name or "default"


def config_from_args(args):
    from .config import DatasetSpec, MethodSpec, RunConfig, load_config

    if args.config:
        cfg = load_config(args.config)
        if any(getattr(args, a, None) for a in ("dataset", "root", "inputs", "methods")) or args.pred:
            raise ConfigError("--config cannot be combined with --dataset/--root/--inputs/--methods/--pred; "
                              "edit the config file instead")
    else:
        names = _csv(args.dataset) or ["sample"]
        if args.root and len(names) > 1:
            raise ConfigError("--root applies to one --dataset; use a --config file for several")
        ds = [DatasetSpec(name=n, root=args.root, split=args.split, frames=_csv(args.frames) or None,
                          limit=args.limit, skip_missing=args.skip_missing) for n in names]
        inputs = [{"name": n} for n in (_csv(args.inputs) if args.inputs is not None else (["sgbm", "bm"] if not args.pred else []))]
        for p in args.pred:
            if "=" not in p:
                raise ConfigError(f"--pred expects NAME=DIR, got '{p}'")
            name, d = p.split("=", 1)
            inputs.append({"name": name, "type": "files", "root": str(Path(d).expanduser().resolve()),
                           "fmt": args.pred_format, "scale": args.pred_scale, "invalid": args.pred_invalid,
                           "negate": args.negate})
        if not inputs:
            raise ConfigError("no input disparity: give --inputs and/or --pred")
        params = {}
        for item in getattr(args, "param", []):
            if "=" not in item or "." not in item.split("=", 1)[0]:
                raise ConfigError(f"--param expects METHOD.KEY=VALUE, got '{item}'")
            k, v = item.split("=", 1)
            m, key = k.split(".", 1)
            params.setdefault(m, {})[key] = _parse_value(v)
        mnames = _csv(getattr(args, "methods", None))
        unknown_p = set(params) - set(mnames) if mnames else set()
        if unknown_p:
            raise ConfigError(f"--param names methods not in --methods: {sorted(unknown_p)}")
        methods = [MethodSpec(name=n, params=params.get(n, {})) for n in mnames]
        cfg = RunConfig(datasets=ds, inputs=inputs, methods=methods, methods_auto=not mnames,
                        reldepth=_reldepth_spec(getattr(args, "reldepth", "auto"), args.reldepth_orientation))
        if params and not mnames:
            raise ConfigError("--param needs --methods")
    cfg.protocol = _protocol_from_args(args, cfg.protocol)
    if args.repeats is not None:
        cfg.repeats = args.repeats
    if args.warmup is not None:
        cfg.warmup = args.warmup
    if args.cache_dir:
        cfg.cache_dir = args.cache_dir
    if args.skip_missing:
        cfg.skip_missing = True
    return cfg


def _executor_from_args(args):
    from .executors import make_executor

    name = args.executor
    if args.workers and name == "serial":
        name = "processes"
    return make_executor(name, workers=args.workers or (2 if name != "serial" else 1),
                         threads_per_worker=args.threads_per_worker, scheduler=args.scheduler)


def default_out(cfg) -> Path:
    labels = "+".join(d.key for d in cfg.datasets)
    from .runner import slug

    return Path("confbench-runs") / f"{slug(labels)}-{cfg.fingerprint()[:8]}"


def cmd_run(args) -> int:
    from .report.tables import render_table2, render_table3, SIM_NOTE
    from .runner import read_results, run

    cfg = config_from_args(args)
    out = Path(args.out or cfg.out or default_out(cfg))
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr))
    from .runner import resolve_methods

    resolve_methods(cfg)  # unknown method names fail here, before any work or notes
    notes = []
    if cfg.reldepth == "auto":
        from .reldepth import best_offline_provider

        cfg.reldepth = best_offline_provider()
        if isinstance(cfg.reldepth, dict) and cfg.reldepth.get("type") == "simulated" or cfg.reldepth == "simulated":
            notes.append(f"confbench: NOTE: no monocular depth model configured (set CONFBENCH_RELDEPTH_MODEL or "
                         f"use --reldepth); using a prior SIMULATED from ground truth: {SIM_NOTE}")

    def planned(tasks, info):
        for n in notes:
            print(n, file=sys.stderr)

    run(cfg, out, executor=_executor_from_args(args), progress=not args.quiet, force=args.force, log=log,
        on_planned=planned)
    from .report.tables import write_tables

    write_tables(out, compare_paper=args.compare_paper)
    if not args.no_plots:
        from .report.plots import write_plots

        write_plots(out)
    meta, pf, sm, _ = read_results(out)
    print(render_table2(meta, sm, args.compare_paper)["md"])
    print(render_table3(meta, sm, pf, args.compare_paper)["md"])
    _print_skips(pf)
    for ds, probs in sorted((meta.get("dataset_problems") or {}).items()):
        for prob in probs:  # only non-empty with --skip-missing: discovery refuses incomplete frames otherwise
            print(f"skipped incomplete frame: {ds}: {prob}", file=sys.stderr)
    print(f"results: {out}")
    # a (frame, input) that could not be evaluated at all is an error unless --skip-missing accepted it
    lost = pf[(pf.method == "optimal") & (pf.status == "skipped")]
    for w in meta.get("warnings", []):
        print(f"confbench: WARNING: {w}", file=sys.stderr)
    accepted = cfg.skip_missing or any(d.skip_missing for d in cfg.datasets)
    if len(lost) and not accepted:
        print(f"confbench: error: {len(lost)} (dataset, input, frame) task(s) could not be evaluated: "
              f"{lost.reason.iloc[0]}; the other results are in {out}; pass --skip-missing to accept "
              f"a partial evaluation", file=sys.stderr)
        return 1
    return 0


def _print_skips(pf) -> None:
    bad = pf[(pf.status != "ok") & (pf.status != "unavailable")]
    if len(bad):
        print(f"skipped or empty: {len(bad)} (dataset, input, frame, method) entries:", file=sys.stderr)
        for (ds, inp, fr, st, why), g in bad.groupby(["dataset", "input", "frame", "status", "reason"]):
            print(f"  {ds} / {inp} / {fr}: {st}: {why} [{', '.join(g.method)}]", file=sys.stderr)
    un = pf[pf.status == "unavailable"]
    if len(un):
        for m, g in un.groupby("method"):
            print(f"not run: {m}: {g.reason.iloc[0]} ({len(g)} frame(s))", file=sys.stderr)


# ----------------------------------------------------------------------------- table / plot


def cmd_table(args) -> int:
    from .report.tables import render_table2, render_table3, write_tables
    from .runner import read_results

    paths = write_tables(args.run, compare_paper=args.compare_paper)
    meta, pf, sm, _ = read_results(args.run)
    t = {"2": render_table2(meta, sm, args.compare_paper), "3": render_table3(meta, sm, pf, args.compare_paper)}
    for which in ("2", "3"):
        if args.which in (which, "all"):
            print(t[which][args.format])
    print("written: " + ", ".join(str(p) for p in paths.values()), file=sys.stderr)
    return 0


def cmd_plot(args) -> int:
    from .report.plots import write_plots

    res = write_plots(args.run, maps=not args.no_maps)
    for p in res["roc"] + res.get("confmaps", []):
        print(p)
    return 0


def cmd_summarize(args) -> int:
    from .runner import summarize

    summarize(args.run)
    return 0


# ----------------------------------------------------------------------------- listings


def cmd_methods(args) -> int:
    from .methods import METHODS, get_method, method_names
    from .methods.base import FAMILIES

    rows = []
    for n in method_names():
        try:
            m = get_method(n)
            rows.append(m.describe())
        except ConfbenchError as exc:
            spec = METHODS.get(n)
            rows.append({"name": n, "family": spec["family"], "needs": sorted(spec["needs"]),
                         "higher_is_better": spec["higher_is_better"], "description": spec["description"],
                         "provenance": f"(needs parameters: {exc})"})
    if args.json:
        print(json.dumps(rows, indent=2, default=str))
        return 0
    for fam in FAMILIES:
        fr = [r for r in rows if r["family"] == fam]
        if not fr:
            continue
        print(f"{fam}:")
        for r in fr:
            orient = "higher = more confident" if r["higher_is_better"] else "higher = LESS confident (negated)"
            print(f"  {r['name']:<14} needs {', '.join(r['needs'])}; {orient}")
            if r.get("description"):
                print(f"  {'':<14} {r['description']}")
            if r.get("provenance"):
                print(f"  {'':<14} provenance: {r['provenance']}")
            prov = r.get("model_provenance")
            prov = prov if isinstance(prov, dict) else {}
            if r.get("model_path") and not r.get("model_missing"):
                trained = ""
                if not prov and r.get("model_iterations"):
                    prov = {"trained_on": r.get("model_training_frames"), "iterations": r["model_iterations"]}
                if prov:
                    n = len(prov.get("trained_on") or [])
                    trained = (f"; trained here on {n} frames not used for evaluation, "
                               f"{prov.get('iterations', '?')} iterations"
                               + (f", {prov['training_minutes']} min" if prov.get("training_minutes") else ""))
                sha = (r.get("model_sha256") or "")[:12]
                print(f"  {'':<14} weights: {Path(r['model_path']).name} (sha256 {sha}…){trained}")
    if METHODS.plugin_errors:
        for k, v in METHODS.plugin_errors.items():
            print(f"plugin '{k}' failed to load: {v}", file=sys.stderr)
    return 0


def cmd_datasets(args) -> int:
    from .datasets import dataset_names, get_dataset

    if args.action == "check":
        if not args.dataset:
            raise ConfigError("datasets check needs --dataset")
        ds = get_dataset(args.dataset)
        rep = ds.check(args.root, split=args.split)
        print(f"{rep.dataset} at {rep.root}: {len(rep.frames)} frame(s)")
        for f in rep.frames:
            print(f"  {f.frame_id}")
        for n in rep.notes:
            print(f"  note: {n}")
        if rep.problems:
            print(f"{len(rep.problems)} problem(s):")
            for p in rep.problems:
                print(f"  problem: {p}")
            return 1
        print("layout OK")
        return 0
    for n in dataset_names():
        ds = get_dataset(n)
        print(f"{n:<18} {ds.description}")
        if ds.layout:
            print(f"{'':<18} layout: {ds.layout}")
    return 0


def cmd_models(args) -> int:
    from .reldepth import models

    if args.action == "fetch":
        if not args.name:
            raise ConfigError("models fetch needs a model name")
        p = models.fetch_model(args.name, **({"sha256": args.sha256} if args.sha256 else {}))
        print(p)
        return 0
    for m in models.list_models():
        status = "cached" if m.get("cached") else "not downloaded"
        print(f"{m['name']:<26} {m.get('provider', '')}, licence {m.get('licence', '?')}, {status}")
        print(f"{'':<26} {m.get('url', '')}  sha256 {m.get('sha256') or 'unknown'}")
    return 0


def cmd_predict(args) -> int:
    from .inputs import onnx_stereo

    return onnx_stereo.run_predict(args) or 0


def cmd_prior_sweep(args) -> int:
    from .sweep import prior_sweep

    cfg = config_from_args(args)
    strengths = [float(s) for s in _csv(args.strengths)]
    out = Path(args.out or (default_out(cfg).parent / (default_out(cfg).name + "-prior-sweep")))
    res = prior_sweep(cfg, strengths, out, methods=_csv(args.sweep_methods), progress=not args.quiet,
                      executor=_executor_from_args(args))
    print(res["markdown"])
    print(f"results: {out}")
    return 0


# ----------------------------------------------------------------------------- main


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(prog="confbench", description="Benchmark stereo disparity-confidence estimation.")
    p.add_argument("--version", action="version", version=f"confbench {__version__}")
    sub = p.add_subparsers(dest="command")
    r = sub.add_parser("run", help="evaluate methods on datasets and write a results folder")
    _add_run_args(r)
    r.set_defaults(func=cmd_run)
    t = sub.add_parser("table", help="Tables II/III (Markdown, LaTeX, CSV) from a results folder")
    t.add_argument("run")
    t.add_argument("--which", choices=["2", "3", "all"], default="all")
    t.add_argument("--format", choices=["md", "tex", "csv"], default="md")
    t.add_argument("--compare-paper", action="store_true", help="put the paper's published figures beside, labelled")
    t.set_defaults(func=cmd_table)
    pl = sub.add_parser("plot", help="ROC and confidence-map figures from a results folder")
    pl.add_argument("run")
    pl.add_argument("--no-maps", action="store_true")
    pl.set_defaults(func=cmd_plot)
    s = sub.add_parser("summarize", help="rebuild per_frame.csv / summary.csv / curves.npz from task files")
    s.add_argument("run")
    s.set_defaults(func=cmd_summarize)
    m = sub.add_parser("methods", help="list confidence methods by family")
    m.add_argument("--json", action="store_true")
    m.set_defaults(func=cmd_methods)
    d = sub.add_parser("datasets", help="list datasets, or check a layout")
    d.add_argument("action", nargs="?", choices=["list", "check"], default="list")
    d.add_argument("--dataset")
    d.add_argument("--root")
    d.add_argument("--split")
    d.set_defaults(func=cmd_datasets)
    mo = sub.add_parser("models", help="list or fetch relative-depth models")
    mo.add_argument("action", nargs="?", choices=["list", "fetch"], default="list")
    mo.add_argument("name", nargs="?")
    mo.add_argument("--sha256", default=None, help="expected checksum (for entries without a known one)")
    mo.set_defaults(func=cmd_models)
    pr = sub.add_parser("predict", help="run a user's ONNX stereo network over a dataset and write disparity maps")
    try:
        from .inputs import onnx_stereo

        onnx_stereo.add_predict_arguments(pr)
    except (ImportError, AttributeError):
        pr.add_argument("rest", nargs=argparse.REMAINDER)
    pr.set_defaults(func=cmd_predict)
    sw = sub.add_parser("prior-sweep", help="DDCV AUC as a simulated prior degrades")
    _add_run_args(sw, sweep=True)
    sw.add_argument("--strengths", default="0,0.25,0.5,0.75,1,1.5,2")
    sw.add_argument("--sweep-methods", default="ddcv,ddcv-ref", help="prior-guided methods to sweep")
    sw.set_defaults(func=cmd_prior_sweep)
    return p


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        # `confbench` alone = the main job on the bundled sample
        args = parser.parse_args(["run"] + (argv or []))
    try:
        return int(args.func(args) or 0)
    except ConfbenchError as exc:
        print(f"confbench: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("confbench: interrupted; finished work is saved — rerun the same command to resume", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
