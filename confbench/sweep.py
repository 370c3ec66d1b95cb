"""``confbench prior-sweep``: how much prior quality DDCV needs.

Runs the prior-guided methods with a relative depth *simulated from ground
truth* at increasing defect strength (0 = GT up to an affine map) and reports
the AUC per strength next to the optimal AUC and the best prior-free method
of the same run, as a table (Markdown/CSV) and a plot. Every output says that
the prior is simulated.
"""
from __future__ import annotations

import copy
from pathlib import Path
from typing import List, Optional


from .atomic import atomic_write_bytes, atomic_write_text
from .config import MethodSpec, RunConfig
from .report.tables import SIM_NOTE, fmt_num


def prior_sweep(cfg: RunConfig, strengths: List[float], out, methods: Optional[List[str]] = None,
                baselines: Optional[List[str]] = ("da", "mdd"), progress: bool = True, executor=None) -> dict:
    import pandas as pd

    from .methods import method_names
    from .results import read_results
    from .run import run

    out = Path(out)
    methods = list(methods or ["ddcv", "ddcv-ref"])
    known = set(method_names())
    base = [b for b in (baselines or []) if b in known]
    rows = []
    for s in strengths:
        c = copy.deepcopy(cfg)
        c.reldepth = {"type": "simulated", "strength": float(s), "seed": 0}
        c.methods = [MethodSpec(name=m) for m in methods + base]
        c.methods_auto = False
        c.save_maps = 0
        sub = out / f"strength-{s:g}"
        run(c, sub, executor=executor, progress=progress, log=None)
        _, _, sm, _ = read_results(sub)
        for r in sm.itertuples():
            rows.append({"strength": s, "dataset": r.dataset, "input": r.input, "method": r.method, "auc": r.auc})
    df = pd.DataFrame(rows)
    wide = df.pivot_table(index=["dataset", "input", "method"], columns="strength", values="auc").reset_index()
    atomic_write_text(out / "prior_sweep.csv", wide.to_csv(index=False, float_format="%.10g", lineterminator="\n"))
    cols = [c for c in wide.columns if not isinstance(c, str)]
    lines = [f"### DDCV AUC vs simulated-prior strength ({SIM_NOTE})", "",
             "| dataset | input | method | " + " | ".join(f"s={c:g}" for c in cols) + " |",
             "|---|---|---|" + "---|" * len(cols)]
    for _, r in wide.iterrows():
        lines.append(f"| {r['dataset']} | {r['input']} | {r['method']} | " + " | ".join(fmt_num(r[c]) for c in cols) + " |")
    lines += ["", f"> Strength 0 = ground truth up to an affine map; larger = stronger monocular-network-like defects "
                  f"(affine, low-frequency distortion, blurred edges, noise). Prior-free rows ({', '.join(base) or 'none'}) "
                  f"and 'optimal' do not depend on the prior and are shown for reference."]
    md = "\n".join(lines) + "\n"
    atomic_write_text(out / "prior_sweep.md", md)
    _plot(df, out / "prior_sweep.png")
    return {"table": wide, "markdown": md}


def _plot(df, path: Path) -> None:
    import io

    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    keys = sorted(set(zip(df.dataset, df.input)))
    fig, axes = plt.subplots(1, len(keys), figsize=(4.8 * len(keys), 3.6), squeeze=False)
    for ax, (ds, inp) in zip(axes.flat, keys):
        g = df[(df.dataset == ds) & (df.input == inp)]
        for m, gm in g.groupby("method"):
            gm = gm.sort_values("strength")
            style = "k--" if m == "optimal" else ("-o" if m.startswith("ddcv") else ":")
            ax.plot(gm.strength, gm.auc, style, label=m, ms=3)
        ax.set_title(f"{ds} — {inp}", fontsize=9)
        ax.set_xlabel("simulated prior defect strength")
        ax.set_ylabel("AUC")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"Prior sweep — {SIM_NOTE.upper()}", fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=130)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
