"""Regenerate results/shared-samples (Tables II/III on the shared real samples) in one command.

    CONFBENCH_SHARED=/path/to/shared python benchmarks/regenerate_shared_samples.py [--workers 2]

Refuses to start from a checkout with uncommitted changes (the run records its git revision, which
must name a real commit, without "+dirty"), or without the official CCNN weights in the model cache
(``confbench models convert ccnn-official --checkpoint $CONFBENCH_SHARED/data/ccnn-official/checkpoint``).
Then, into a fresh folder: ``confbench run --config benchmarks/shared_samples.toml`` (the config's
timing: warm-up and repeats; the first frame's maps kept for the figures), the tables (plain, with the paper's figures beside, and the
paper-shaped ``table2_paper.{md,tex}``), the figures and ``report.html`` — all rendered from the run's
files — and replaces results/shared-samples with it, keeping its README.md, .gitignore and cost-volume/. The run's internals
(``tasks/``, ``cache/``, ``maps/``) are not kept. tests/test_committed_results.py re-renders the tables
from the committed files and compares them with the committed ones.
"""
import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEST = ROOT / "results" / "shared-samples"
INTERNALS = ("tasks", "cache", "maps")


def sh(*cmd, env=None):
    print("+ " + " ".join(cmd), flush=True)
    subprocess.run(cmd, cwd=ROOT, check=True, env=env)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workers", type=int, default=1, help="tasks in parallel (process pool); timing stays isolated")
    ap.add_argument("--work", default="confbench-runs/shared-samples-regen", help="the fresh run folder (then moved)")
    a = ap.parse_args(argv)
    if not os.environ.get("CONFBENCH_SHARED"):
        sys.exit("regenerate_shared_samples: set CONFBENCH_SHARED to the folder holding data/ and models/")
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.strip()
    if dirty:
        sys.exit("regenerate_shared_samples: the checkout has uncommitted changes; commit them first (the run "
                 "records its git revision):\n" + dirty)
    from confbench.methods.ccnn_official import cached_path

    if cached_path() is None:
        sys.exit("regenerate_shared_samples: ccnn-official is not in the model cache; run: confbench models convert "
                 "ccnn-official --checkpoint $CONFBENCH_SHARED/data/ccnn-official/checkpoint")
    work = ROOT / a.work
    if work.exists():
        shutil.rmtree(work)
    cb = [sys.executable, "-m", "confbench"]
    sh(*cb, "run", "--config", "benchmarks/shared_samples.toml", "--out", str(work), "--compare-paper",
       "--keep-going", "--workers", str(a.workers), "--quiet")
    sh(*cb, "table", str(work), "--out", str(work / "tables"))
    sh(*cb, "table", str(work), "--compare-paper", "--out", str(work / "tables"))
    for fmt in ("md", "tex"):
        sh(*cb, "table", str(work), "--paper", "--format", fmt, "--out", str(work / "tables" / f"table2_paper.{fmt}"))
    sh(*cb, "plot", str(work))
    sh(*cb, "report", str(work))
    for d in INTERNALS:
        shutil.rmtree(work / d, ignore_errors=True)
    kept_text = {n: (DEST / n).read_text() for n in ("README.md", ".gitignore") if (DEST / n).exists()}
    keep = [DEST / "cost-volume"] if (DEST / "cost-volume").exists() else []
    tmp_keep = ROOT / "confbench-runs" / "cost-volume.keep"
    for k in keep:
        shutil.rmtree(tmp_keep, ignore_errors=True)
        shutil.move(str(k), tmp_keep)
    shutil.rmtree(DEST, ignore_errors=True)
    shutil.move(str(work), DEST)
    for n, text in kept_text.items():
        (DEST / n).write_text(text)
    if keep:
        shutil.move(str(tmp_keep), DEST / "cost-volume")
    print(f"regenerated {DEST.relative_to(ROOT)}; update its README.md (date, revision, figures) and commit")
    return 0


if __name__ == "__main__":
    sys.exit(main())
