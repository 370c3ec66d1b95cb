"""confbench command line: subcommands only; expected failures become one-line errors (exit 1).

    confbench run [--dataset sample] [--inputs sgbm,bm] [--methods ...] [--out DIR]
    confbench table RUN [--compare-paper]
    confbench plot RUN [--plot-methods ddcv,ccnn] [--per-frame]
    confbench compare RUN_A RUN_B ... [--allow-protocol-mismatch]
    confbench report RUN
    confbench methods
    confbench datasets [check --dataset X --root R]
    confbench models [list | fetch NAME | convert NAME --checkpoint DIR | --tflite FILE | convert sednet FILE.pth --list LIST]
    confbench predict --onnx MODEL --dataset X --root R --out DIR
    confbench prior-sweep [--dataset sample] [--strengths 0,0.25,...]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import List, Optional, Tuple

from .config import config_from_args, parse_pred, split_csv  # noqa: F401  (parse_pred: predict)
from .commands.arguments import add_models_args, add_predict_args, add_run_args, add_table_args
from .errors import ConfbenchError, ConfigError


# ----------------------------------------------------------------------------- run


def _executor_from_args(args):
    from .executors import make_executor

    name = args.executor
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    if args.threads_per_worker is not None and args.threads_per_worker < 1:
        raise ConfigError(f"--threads-per-worker must be >= 1, got {args.threads_per_worker}")
    if args.workers and name == "serial":
        name = "processes"
    return make_executor(name, workers=args.workers or (2 if name != "serial" else 1),
                         threads_per_worker=args.threads_per_worker, scheduler=args.scheduler,
                         allocator=args.allocator)


def default_out(cfg) -> Path:
    from .naming import slug

    labels = "+".join(d.key for d in cfg.datasets)
    return Path("confbench-runs") / f"{slug(labels)}-{cfg.fingerprint()[:8]}"


def cmd_run(args) -> int:
    from .report.tables import SIM_NOTE, write_tables
    from .results import read_results
    from .run.driver import run_benchmark

    cfg = config_from_args(args)
    out = Path(args.out or cfg.out or default_out(cfg))
    err = lambda *a: print(*a, file=sys.stderr)  # noqa: E731
    log = (lambda *a: None) if args.quiet else err
    executor = _executor_from_args(args)

    def planned(plan):
        for o in cfg.overrides:
            err(f"confbench: override: {o}")
        for n in cfg.notes:
            err(f"confbench: {n}")
        for n in plan.notes:
            err(f"confbench: note: {n}")
        for o in plan.overrides:
            err(f"confbench: WARNING: {o}")
        from .run.driver import is_simulated

        if is_simulated(plan.reldepth):
            if any("reldepth" in m.needs for m in plan.methods):
                err(f"confbench: NOTE: no monocular depth model configured (set CONFBENCH_RELDEPTH_MODEL or "
                    f"use --reldepth); using a prior SIMULATED from ground truth: {SIM_NOTE}")
        elif isinstance(plan.reldepth, dict) and plan.reldepth.get("why"):
            err(f"confbench: relative depth (auto): {plan.reldepth['why']}")

    outcome = run_benchmark(cfg, out, executor=executor, progress=not args.quiet, force=args.force, log=log,
                  on_planned=planned)
    write_tables(out, compare_paper=args.compare_paper)
    if not args.no_plots:
        from .report.plots import write_plots

        write_plots(out, maps=False)   # the ROC figure; map figures: `confbench plot RUN`, or the report
    problem = outcome.error(out)
    if problem:
        err(f"confbench: error: {problem}")
        return 1
    from .report.console import closing_line, console_summary
    from .results import read_statistics

    meta, pf, sm, _ = read_results(out)
    blocks = console_summary(meta, sm, pf, read_statistics(out))
    print(blocks["table2"])
    print(blocks["table3"])
    _print_skips(pf, outcome)
    for ds, probs in sorted((meta.get("dataset_problems") or {}).items()):
        for prob in probs:  # only non-empty with --skip-missing: discovery refuses incomplete frames otherwise
            err(f"skipped incomplete frame: {ds}: {prob}")
    for w in outcome.warnings:
        err(f"confbench: WARNING: {w}")
    for f in outcome.failures:
        err(f"confbench: WARNING: failed (accepted with --keep-going): {f}")
    print(closing_line(out))
    return 0


def _print_skips(pf, outcome) -> None:
    bad = pf[(pf.status != "ok") & (pf.status != "unavailable")]
    if len(bad):
        print(f"skipped or empty: {len(bad)} (dataset, input, frame, method) entries:", file=sys.stderr)
        for (ds, inp, fr, st, why), g in bad.groupby(["dataset", "input", "frame", "status", "reason"]):
            print(f"  {ds} / {inp} / {fr}: {st}: {why} [{', '.join(g.method)}]", file=sys.stderr)
    if outcome.not_applicable:
        print("did not apply to these inputs (methods = auto): " + "; ".join(outcome.not_applicable), file=sys.stderr)
    for n in outcome.not_run:  # accepted with --keep-going
        print(f"confbench: WARNING: not run (accepted with --keep-going): {n}", file=sys.stderr)


# ----------------------------------------------------------------------------- table / plot


def cmd_table(args) -> int:
    """Print tables rendered from a saved run; write files only where ``--out`` says (the run
    folder is only read, so a read-only folder works)."""
    from .atomic import atomic_write_text
    from .results import read_results, read_statistics

    if args.paper:
        from .report.paper_table import render_paper_table

        meta, _, sm, _ = read_results(args.run)
        methods = [m.strip() for m in args.methods.split(",") if m.strip()] if args.methods else None
        text = render_paper_table(meta, sm, read_statistics(args.run), methods, args.format)
        if args.out:
            atomic_write_text(Path(args.out), text)
            print(f"written: {args.out}", file=sys.stderr)
        else:
            print(text, end="")
        return 0
    if args.methods:
        raise ConfigError("--methods selects the columns of --paper; without --paper every method is shown")
    from .report.tables import render_tables, write_tables

    if args.out:
        paths, rendered = write_tables(args.run, compare_paper=args.compare_paper, dest=args.out)
        print("written: " + ", ".join(str(p) for p in paths.values()), file=sys.stderr)
    else:
        meta, pf, sm, _ = read_results(args.run)
        rendered = render_tables(meta, sm, pf, read_statistics(args.run), args.compare_paper)
    for which in ("2", "3"):
        if args.which in (which, "all"):
            print(rendered[f"table{which}"][args.format])
    return 0


def cmd_plot(args) -> int:
    from .report.plots import write_plots

    methods = [m.strip() for m in args.plot_methods.split(",") if m.strip()] if args.plot_methods else None
    res = write_plots(args.run, maps=not args.no_maps, methods=methods, per_frame=args.per_frame)
    for p in res["roc"] + res.get("confmaps", []) + res.get("roc_frames", []):
        print(p)
    return 0


def cmd_summarize(args) -> int:
    from .results import summarize

    if args.workers is None and args.scheduler is None:
        summarize(args.run, progress=True)
        return 0
    from .results.dask_pool import DaskPool

    with DaskPool(workers=args.workers, scheduler=args.scheduler, frames_per_partition=args.frames_per_partition) as pool:
        summarize(args.run, progress=True, pool=pool)
    return 0


# ----------------------------------------------------------------------------- listings


def cmd_methods(args) -> int:
    from .methods import METHODS, get_method, method_names
    from .methods.base import FAMILIES

    if getattr(args, "markdown", False):
        from .report.methods_page import methods_markdown

        sys.stdout.write(methods_markdown())
        return 0

    fams = FAMILIES
    if args.family:
        if args.family not in FAMILIES:
            raise ConfigError(f"--family {args.family!r}: not a method family (families: {', '.join(FAMILIES)})")
        fams = (args.family,)
    rows = []
    for n in method_names():
        if METHODS.get(n).family not in fams:
            continue
        try:
            m = get_method(n)
            rows.append(m.describe())
        except ConfbenchError as exc:
            rows.append({**METHODS.get(n).summary(), "provenance": f"(needs parameters: {exc})"})
    if args.json:
        print(json.dumps(rows, indent=2, default=str))
        return 0
    if args.brief:
        for fam in fams:
            names = [r["name"] for r in rows if r["family"] == fam]
            if names:
                print(f"{fam} ({len(names)}): " + ", ".join(names))
        return 0
    for fam in fams:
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

    if args.action == "list" and args.dataset and args.root:
        args.action = "check"          # `datasets --dataset D --root R` checks that layout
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
    from . import models

    if args.action == "convert":
        from .models.convert import cmd_convert

        return cmd_convert(args)
    if args.action == "fetch":
        if not args.name:
            raise ConfigError("models fetch needs a model name")
        p = models.fetch_model(args.name, **({"sha256": args.sha256} if args.sha256 else {}))
        print(p)
        return 0
    for m in models.list_models():
        status = "cached" if m.get("cached") else ("not downloaded" if m.get("url") else "not converted")
        print(f"{m['name']:<26} {m.get('provider', '')}, licence {m.get('licence', '?')}, {status}")
        print(f"{'':<26} {m.get('url') or 'create: ' + str(m.get('convert'))}  sha256 {m.get('sha256') or 'unknown'}")
    return 0


def _parse_size(text) -> Optional[Tuple[int, int]]:
    """``--input-size HxW`` -> (H, W)."""
    if text is None:
        return None
    parts = str(text).lower().replace(",", "x").split("x")
    try:
        h, w = (int(p) for p in parts)
    except ValueError:
        raise ConfigError(f"--input-size must look like HxW (e.g. 480x640), got {text!r}") from None
    return h, w


def cmd_predict(args) -> int:
    """``confbench predict``: prints the number of maps written and the output folder."""
    from .datasets.base import get_dataset
    from .inputs.onnx_stereo import layout_format, output_path, predict_dataset

    frames = get_dataset(args.dataset).frames(args.root, split=getattr(args, "split", None),
                                              skip_missing=getattr(args, "skip_missing", False))
    out = Path(args.out)
    layout, name = getattr(args, "layout", "flat"), getattr(args, "result_name", "CB")
    fmt = layout_format(layout, args.fmt)
    before = {p for p in (output_path(out, f, fmt, layout, name) for f in frames) if p.exists()}
    paths = predict_dataset(args.onnx, frames, out, preset=args.preset, input_size=_parse_size(args.input_size),
                            pad_multiple=args.pad_multiple, normalize=args.normalize,
                            channel_order=args.channel_order, output_channel=args.output_channel,
                            output_scale=args.output_scale, fit=args.fit, init_model=args.init_model,
                            fmt=args.fmt, providers=args.provider, threads=args.threads,
                            progress=not args.quiet, overwrite=args.overwrite, layout=layout, name=name)
    skipped = 0 if args.overwrite else len(before)
    print(f"{len(paths) - skipped} maps written, {skipped} already present: {out}")
    return 0


def cmd_prior_sweep(args) -> int:
    from .sweep import prior_sweep

    cfg = config_from_args(args)
    strengths = [float(s) for s in split_csv(args.strengths)]
    out = Path(args.out or (default_out(cfg).parent / (default_out(cfg).name + "-prior-sweep")))
    res = prior_sweep(cfg, strengths, out, methods=split_csv(args.sweep_methods), progress=not args.quiet,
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
    add_run_args(r)
    r.set_defaults(func=cmd_run)
    t = sub.add_parser("table", help="Tables II/III (Markdown, LaTeX, CSV) from a results folder (read only)",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_table_args(t)
    t.set_defaults(func=cmd_table)
    pl = sub.add_parser("plot", help="ROC and confidence-map figures from a results folder")
    pl.add_argument("run", help="a results folder written by 'confbench run'")
    pl.add_argument("--no-maps", action="store_true", help="only the ROC figure, no confidence-map figures")
    pl.add_argument("--plot-methods", default=None, help="methods to draw, comma-separated, e.g. ddcv,ccnn,otb")
    pl.add_argument("--per-frame", action="store_true", help="also one ROC figure per (dataset, input, frame)")
    pl.set_defaults(func=cmd_plot)
    from .report.commands import add_subcommands

    add_subcommands(sub)  # confbench compare RUN_A RUN_B ..., confbench report RUN
    from .training.command import add_subcommand as add_train

    add_train(sub)  # confbench train ccnn|lgc|otb|sednet-head ...
    s = sub.add_parser("summarize", help="rebuild per_frame.csv / summary.csv / curves.npz from task files")
    s.add_argument("run", help="a results folder written by 'confbench run'")
    s.add_argument("--workers", type=int, default=None,
                   help="pool the curves as a Dask job on a local cluster of N worker processes")
    s.add_argument("--scheduler", default=None, help="pool the curves on a running Dask cluster (tcp://HOST:8786)")
    s.add_argument("--frames-per-partition", type=int, default=32,
                   help="stored frames one worker reads per pass (Dask pooling; default 32)")
    s.set_defaults(func=cmd_summarize)
    m = sub.add_parser("methods", help="list confidence methods by family")
    m.add_argument("--json", action="store_true", help="every method's full record as JSON")
    m.add_argument("--family", default=None,
                   help="only this family (prior-guided, learned-onnx, hand-crafted, cost-volume, precomputed, other)")
    m.add_argument("--brief", action="store_true", help="one line per family: its method names")
    m.add_argument("--markdown", action="store_true", help="the docs/methods.md page, generated from the registry")
    m.set_defaults(func=cmd_methods)
    d = sub.add_parser("datasets", help="list datasets, or check a layout")
    d.add_argument("action", nargs="?", choices=["list", "check"], default="list",
                   help="list the adapters, or check a dataset's layout (default list; --dataset with --root checks)")
    d.add_argument("--dataset", help="dataset adapter name (kitti2015, middlebury, eth3d, folder, ...)")
    d.add_argument("--root", help="the dataset's root folder")
    d.add_argument("--split", help="dataset split, e.g. training, Q, H (default: the adapter's)")
    d.set_defaults(func=cmd_datasets)
    mo = sub.add_parser("models", help="list, fetch or convert models")
    add_models_args(mo)
    mo.set_defaults(func=cmd_models)
    from .commands.init import add_init_parser

    add_init_parser(sub)
    pr = sub.add_parser("predict", help="run a user's ONNX stereo network over a dataset and write disparity maps")
    add_predict_args(pr)
    pr.set_defaults(func=cmd_predict)
    sw = sub.add_parser("prior-sweep", help="DDCV AUC as a simulated prior degrades")
    add_run_args(sw, sweep=True)
    sw.add_argument("--strengths", default="0,0.25,0.5,0.75,1,1.5,2",
                    help="simulated prior degradations to sweep, comma-separated (0 = the GT's own depth order; "
                         "default 0,0.25,0.5,0.75,1,1.5,2)")
    sw.add_argument("--sweep-methods", default="ddcv,ddcv-ref", help="prior-guided methods to sweep (default ddcv,ddcv-ref)")
    sw.set_defaults(func=cmd_prior_sweep)
    return p


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        # `confbench` alone = the main job on the bundled sample
        args = parser.parse_args(["run"] + (argv or []))
    from .interrupt import sigint_raises

    try:
        with sigint_raises():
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
