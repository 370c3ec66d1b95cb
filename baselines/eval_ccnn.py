"""Shipped vs newly trained vs official CCNN on the shared evaluation frames (SGBM input, default protocol).

Usage::

    python -m baselines.eval_ccnn --checkpoint baselines/checkpoints/ccnn_official_schedule.pt \\
        [--official ../shared/data/ccnn-official/checkpoint] [--export]

Runs ``confbench run`` (API) on KITTI 2015 training 000046_10 / 000005_10,
MiddEval3 Q Motorcycle and MiddEval3 H Teddy with confbench's ``sgbm`` input,
protocol ``default`` (density-EPE AUC), methods: the shipped ``ccnn``
(``confbench/models/ccnn.onnx``), the checkpoint exported to a temporary ONNX
(``ccnn-new``), ``ccnn-official`` (official weights converted from the
checkpoint, when given) and ``optimal``; prints AUC x100 per frame and their
mean. ``--export`` then writes the checkpoint to ``confbench/models/ccnn.onnx``
(+ sidecar with the schedule fraction) **only if** its mean per-frame AUC is
lower than the shipped model's.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SHARED = ROOT.parent / "shared"
SCHEDULE = 595140


def _toml(shared: Path, new_onnx: Path, official) -> str:
    meth = ['{name = "ccnn", label = "ccnn-shipped"}',
            f'{{name = "ccnn", label = "ccnn-new", params = {{model = "{new_onnx}"}}}}']
    if official:
        meth.append(f'{{name = "ccnn-official", params = {{checkpoint = "{official}"}}}}')
    ds = [("kitti2015", "KITTI 2015", shared / "data/kitti2015", 'split = "training"'),
          ("middlebury", "MiddEval3 Q", shared / "data/middlebury/MiddEval3", 'split = "Q"'),
          ("middlebury", "MiddEval3 H", shared / "data/middlebury/MiddEval3", 'split = "H"')]
    out = ['protocol = "default"', 'reldepth = "none"', f"methods = [{', '.join(meth)}]",
           "[timing]", "warmup = 0", "repeats = 1"]
    for name, label, root, extra in ds:
        out += ["[[datasets]]", f'name = "{name}"', f'label = "{label}"', f'root = "{root}"', extra,
                'inputs = ["sgbm"]']
    out += ["[[inputs]]", 'name = "sgbm"']
    return "\n".join(out) + "\n"


def evaluate(checkpoint: Path, shared: Path, official=None, workdir=None):
    """Per-frame AUC x100 rows ``{frame: {method: auc}}`` and the temporary ONNX of the checkpoint."""
    import torch

    from confbench.config import load_config
    from confbench.results import read_results
    from confbench.run import run

    from .export import export_model, load_checkpoint, write_sidecar

    torch.set_num_threads(1)
    wd = Path(workdir or tempfile.mkdtemp(prefix="eval-ccnn-"))
    new = wd / "ccnn_new.onnx"
    m, ck = load_checkpoint("ccnn", checkpoint)
    export_model(m, "ccnn", new)
    write_sidecar("ccnn", new, ck)
    cfg_path = wd / "eval.toml"
    cfg_path.write_text(_toml(shared, new, official))
    cfg = load_config(cfg_path)
    run(cfg, wd / "run", progress=False, force=True, log=lambda *a: None)
    _, pf, _, _ = read_results(wd / "run")
    pf = pf[pf.status == "ok"]
    rows = {}
    for _, r in pf.iterrows():
        rows.setdefault(f"{r.dataset} {r.frame}", {})[r.method] = float(r.auc)  # per_frame.csv holds AUC x100
    return rows, new, ck


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.eval_ccnn")
    ap.add_argument("--checkpoint", type=Path, required=True)
    ap.add_argument("--official", default=None, help="the official CCNN checkpoint folder (ccnn-official)")
    ap.add_argument("--shared", type=Path, default=DEFAULT_SHARED)
    ap.add_argument("--export", action="store_true", help="ship the checkpoint if it beats the shipped ccnn")
    a = ap.parse_args(argv)
    rows, new, ck = evaluate(a.checkpoint, a.shared, a.official)
    methods = ["ccnn-shipped", "ccnn-new"] + (["ccnn-official"] if a.official else []) + ["optimal"]
    it = ck["train"]["iteration"]
    print(f"checkpoint: {it} iterations = {it / SCHEDULE:.1%} of the official {SCHEDULE:,} (batch 64)")
    print("| frame (SGBM input) | " + " | ".join(methods) + " |")
    print("|---" * (len(methods) + 1) + "|")
    for f in sorted(rows):
        print(f"| {f} | " + " | ".join(f"{rows[f].get(m, float('nan')):.1f}" for m in methods) + " |")
    mean = {m: sum(rows[f][m] for f in rows) / len(rows) for m in methods if all(m in rows[f] for f in rows)}
    print("| mean of frames | " + " | ".join(f"{mean.get(m, float('nan')):.1f}" for m in methods) + " |")
    better = mean["ccnn-new"] < mean["ccnn-shipped"]
    print(f"new vs shipped: mean AUC x100 {mean['ccnn-new']:.2f} vs {mean['ccnn-shipped']:.2f} -> "
          f"{'better' if better else 'NOT better'}")
    if a.export:
        if not better:
            print("not exported: the checkpoint does not beat the shipped ccnn")
            return 0
        from . import data as D
        from .export import export_model, load_checkpoint, write_sidecar

        out = ROOT / "confbench" / "models" / "ccnn.onnx"
        m, ck = load_checkpoint("ccnn", a.checkpoint)
        export_model(m, "ccnn", out)
        side = write_sidecar("ccnn", out, ck)
        side["schedule"] = {"target_iterations": SCHEDULE, "target_batch": 64, "iterations_reached": it,
                            "fraction_reached": round(it / SCHEDULE, 4),
                            "optimizer": "Adam lr 1e-3 (/10 at iteration 425,100, not reached)" if it < 425100
                            else "Adam lr 1e-3, /10 at iteration 425,100"}
        side["excluded_from_training"] = D.EXCLUDED
        side["deviations"] = [d.replace("a few minutes of CPU training, far fewer iterations than the paper",
                                        f"{it:,} of the paper's {SCHEDULE:,} iterations ({it / SCHEDULE:.1%}) "
                                        f"on a shared 2-core CPU") for d in side["deviations"]]
        side["evaluation_auc_x100_sgbm_default_protocol"] = rows
        out.with_suffix(".json").write_text(json.dumps(side, indent=2) + "\n")
        print(f"exported {out} ({side['sha256'][:16]}...)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
