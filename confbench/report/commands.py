"""The ``compare`` and ``report`` subcommands (argument definitions and handlers)."""
from __future__ import annotations

import sys
from pathlib import Path

from ..config import split_csv


def cells_report(runs) -> str:
    """One line per run after the first: its CSVs and curves against the first's, cell by cell
    (timing columns left out), via :func:`confbench.results.compare.compare_folders`."""
    from ..results.compare import compare_folders

    lines = []
    for run in runs[1:]:
        r = compare_folders(runs[0], run)
        parts = []
        for name in ("per_frame.csv", "summary.csv", "curves.npz"):
            rec = r.get(name, {})
            n = rec.get("rows", rec.get("keys", "?"))
            parts.append(f"{name} {'identical' if rec.get('identical') else 'DIFFERS'} ({n} "
                         f"{'keys' if name.endswith('npz') else 'rows'}"
                         + (f", {rec['differing_cells']} differing cells" if rec.get("differing_cells") else "") + ")")
        verdict = "equal in every non-timing cell" if r["identical"] else "NOT equal"
        lines.append(f"{run} vs {runs[0]}: {verdict}: " + "; ".join(parts)
                     + (f"; unreadable: {', '.join(r['unreadable'][:3])}" if r["unreadable"] else ""))
    return "\n".join(lines)


def cmd_compare(args) -> int:
    from ..atomic import atomic_write_text
    from .compare import compare_runs

    if args.cells:
        print(cells_report(args.runs))
        return 0

    res = compare_runs(args.runs, allow_protocol_mismatch=args.allow_protocol_mismatch, match=args.match,
                       n_boot=args.n_boot, seed=args.seed)
    print(res[args.format])
    if args.out:
        p = Path(args.out)
        atomic_write_text(p, res[args.format])
        print(f"written: {p}", file=sys.stderr)
    return 0


def cmd_report(args) -> int:
    from .html import write_report

    print(write_report(args.run, args.out, plot_methods=split_csv(args.plot_methods) or None))
    return 0


def add_subcommands(sub) -> None:
    c = sub.add_parser("compare", help="the same methods across saved runs, with differences and intervals")
    c.add_argument("runs", nargs="+", metavar="RUN", help="results folders; the first is the reference")
    c.add_argument("--allow-protocol-mismatch", action="store_true",
                   help="compare runs whose protocols differ (the table says so)")
    c.add_argument("--match", choices=["entry", "method"], default="entry",
                   help="match (dataset, input, method) entries, or methods alone (one dataset/input per run; "
                        "default entry)")
    c.add_argument("--format", choices=["md", "csv"], default="md", help="table format (default md)")
    c.add_argument("--out", default=None, help="also write the table to this file")
    c.add_argument("--n-boot", type=int, default=1000, help="bootstrap resamples (default 1000)")
    c.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    c.add_argument("--cells", action="store_true",
                   help="only whether the runs' CSVs and curves are equal cell by cell (timings left out)")
    c.set_defaults(func=cmd_compare)
    r = sub.add_parser("report", help="one static HTML page (tables, ROC, maps, per-frame results) of a run")
    r.add_argument("run", help="a results folder written by 'confbench run'")
    r.add_argument("--out", default=None, help="page path (default: RUN/report.html)")
    r.add_argument("--plot-methods", default=None, help="methods the ROC panels draw by default, comma-separated (default: the best 3 "
                   "of each panel, DDCV and the optimum; the page's checkboxes show any other)")
    r.set_defaults(func=cmd_report)
