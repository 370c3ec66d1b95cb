"""Tables II and III from a saved results folder, as Markdown, LaTeX (booktabs) and CSV.

Table II: one row per (dataset, input network): input EPE (px), coverage,
one AUC column per method, optimal AUC; the best method per row is bold
(lowest AUC: ``METRIC_INFO["auc"]["higher_is_better"]`` is False).
Table III: time per megapixel (ms, median over frames) per method.
Every table carries a footer with the protocol, the relative-depth source
(and, when it was simulated, the words "relative depth simulated from ground
truth") and the machine.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

from ..atomic import atomic_write_text
from ..metrics.info import METRIC_INFO
from . import paper

SIM_NOTE = "relative depth simulated from ground truth"


def fmt_num(x, digits: int = 3) -> str:
    """Three significant digits like the paper (72.5, 9.51, 111), '-' for missing."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    x = float(x)
    if x == 0:
        return "0"
    mag = int(math.floor(math.log10(abs(x))))
    dec = max(digits - 1 - mag, 0)
    return f"{x:.{dec}f}"


def method_order(meta: dict, present: List[str]) -> List[str]:
    order = [m for m in meta.get("method_order", list(meta.get("methods", {}))) if m in present]
    return order + [m for m in present if m not in order and m != "optimal"]


def reldepth_label(meta: dict) -> str:
    rd = meta.get("reldepth")
    if rd in (None, "none"):
        return "none"
    text = rd if isinstance(rd, str) else ", ".join(f"{k}={v}" for k, v in rd.items())
    if meta.get("reldepth_simulated"):
        text += f" — {SIM_NOTE.upper()}"
    return text


def footer(meta: dict) -> List[str]:
    mach = meta.get("machine", {})
    text = meta.get("protocol_text", "")
    lines = [text if text.startswith("Protocol") else f"Protocol '{meta['protocol'].get('name', '?')}': {text}",
             f"Relative depth prior: {reldepth_label(meta)}.",
             f"Machine: {mach.get('cpu', '?')}; GPU: {mach.get('gpu') or 'none'}; "
             f"confbench git {meta.get('git') or 'unknown'}."]
    if meta.get("reldepth_simulated"):
        lines.append(f"NOTE: {SIM_NOTE}; DDCV figures here measure the method with a synthetic prior, "
                     f"not with a monocular network.")
    return lines


def table2_frame(meta: dict, summary) -> "pd.DataFrame":
    import pandas as pd

    rows = []
    ok = summary[summary.n_frames > 0]
    methods = method_order(meta, [m for m in dict.fromkeys(ok.method) if m != "optimal"])
    for (ds, inp), g in ok.groupby(["dataset", "input"], sort=False):
        by = {r.method: r for r in g.itertuples()}
        first = next(iter(by.values()))
        row = {"dataset": ds, "input": inp, "input EPE": first.input_epe, "D1": first.input_d1,
               "coverage": first.coverage, "frames": int(by["optimal"].n_frames) if "optimal" in by else 0}
        for m in methods:
            row[m] = by[m].auc if m in by else np.nan
        row["optimal"] = by["optimal"].auc if "optimal" in by else np.nan
        rows.append(row)
    return pd.DataFrame(rows, columns=["dataset", "input", "input EPE", "D1", "coverage", "frames"] + methods + ["optimal"])


def _best(row, methods) -> Optional[str]:
    vals = {m: row[m] for m in methods if isinstance(row[m], (int, float)) and math.isfinite(row[m])}
    if not vals:
        return None
    pick = max if METRIC_INFO["auc"]["higher_is_better"] else min
    return pick(vals, key=vals.get)


def _md(headers, body, bold) -> str:
    out = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    for cells, b in zip(body, bold):
        out.append("| " + " | ".join(f"**{c}**" if i in b else c for i, c in enumerate(cells)) + " |")
    return "\n".join(out)


def _tex_escape(s: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"), ("#", r"\#"),
                 ("$", r"\$"), ("{", r"\{"), ("}", r"\}")):
        s = s.replace(a, b)
    return s


def _tex(headers, body, bold, caption) -> str:
    cols = "l" * 2 + "r" * (len(headers) - 2)
    out = [r"\begin{table}[t]", r"\centering", rf"\caption{{{_tex_escape(caption)}}}",
           rf"\begin{{tabular}}{{{cols}}}", r"\toprule", " & ".join(_tex_escape(h) for h in headers) + r" \\",
           r"\midrule"]
    for cells, b in zip(body, bold):
        out.append(" & ".join(rf"\textbf{{{_tex_escape(c)}}}" if i in b else _tex_escape(c)
                              for i, c in enumerate(cells)) + r" \\")
    out += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(out)


def render_table2(meta: dict, summary, compare_paper: bool = False) -> Dict[str, str]:
    df = table2_frame(meta, summary)
    methods = [c for c in df.columns if c not in ("dataset", "input", "input EPE", "D1", "coverage", "frames", "optimal")]
    scale = meta["protocol"].get("scale", 100.0)
    metric = meta["protocol"].get("metric", "epe")
    auc_name = f"density-{'EPE' if metric == 'epe' else 'bad-' + str(meta['protocol'].get('tau', 3))} AUC" + \
               (f" x{scale:g}" if scale != 1 else " (fraction)")
    headers = ["dataset", "input network", "input EPE", "D1 %", "coverage %", "frames"] + methods + ["optimal"]
    body, bold = [], []
    for _, r in df.iterrows():
        cells = [str(r["dataset"]), str(r["input"]), fmt_num(r["input EPE"]),
                 fmt_num(100 * r["D1"]), fmt_num(100 * r["coverage"]), str(r["frames"])]
        cells += [fmt_num(r[m]) for m in methods] + [fmt_num(r["optimal"])]
        body.append(cells)
        b = _best(r, methods)
        bold.append({6 + methods.index(b)} if b else set())
        if compare_paper:
            pd_, pi = paper.paper_dataset(str(r["dataset"])), paper.paper_input(str(r["input"]))
            if pd_ and pi and (pd_, pi) in paper.TABLE2:
                epe, aucs, opt = paper.TABLE2[(pd_, pi)]
                pcells = [f"paper: {pd_}", f"paper: {pi}", fmt_num(epe), "-", "-", "-"]
                pcells += [fmt_num(aucs.get(paper.METHOD_TO_PAPER.get(m, ""), float("nan"))) for m in methods]
                pcells += [fmt_num(opt)]
                body.append(pcells)
                bold.append(set())
    title = f"Table II — {auc_name} of confidence methods per input disparity (lower is better; best per row in bold)"
    foot = footer(meta)
    if compare_paper:
        foot.append("Rows starting with 'paper:' are the figures PUBLISHED in the DDCV paper "
                    f"({paper.PAPER_CITATION}) on the full datasets with their networks and weights; "
                    "they were not computed by confbench.")
        if not any(c[0].startswith("paper:") for c in body):
            foot.append("No computed row matches a paper row (dataset KITTI/Middlebury/ETH3D x input "
                        "SEDNet/Un-ViTAStereo/IGEV-Stereo/CREStereo); the paper's table follows.")
    md = f"### {title}\n\n" + _md(headers, body, bold) + "\n\n" + "\n".join(f"> {l}" for l in foot) + "\n"
    if compare_paper:
        md += "\n" + paper_table2_markdown()
    tex = _tex(headers, body, bold, title) + "\n% " + "\n% ".join(foot) + "\n"
    csv = df.to_csv(index=False, float_format="%.10g", lineterminator="\n")
    return {"md": md, "tex": tex, "csv": csv}


def paper_table2_markdown() -> str:
    h = ["dataset", "input network", "input EPE"] + paper.TABLE2_METHODS + ["optimal"]
    body, bold = [], []
    for (ds, inp), (epe, aucs, opt) in paper.TABLE2.items():
        body.append([ds, inp, fmt_num(epe)] + [fmt_num(aucs[m]) for m in paper.TABLE2_METHODS] + [fmt_num(opt)])
        b = min(paper.TABLE2_METHODS, key=lambda m: aucs[m])
        bold.append({3 + paper.TABLE2_METHODS.index(b)})
    return ("### Table II as PUBLISHED in the paper (not computed by confbench)\n\n" + _md(h, body, bold) + "\n")


def table3_frame(meta: dict, summary, per_frame) -> "pd.DataFrame":
    import pandas as pd

    ok = per_frame[(per_frame.status == "ok") & (per_frame.method != "optimal")]
    rows = []
    methods = method_order(meta, list(dict.fromkeys(ok.method)))
    for m in methods:
        g = ok[ok.method == m]
        fam = meta.get("methods", {}).get(m, {}).get("family", "")
        row = {"method": m, "family": fam, "ms_per_mp": float(g.ms_per_mp.median()), "frames": int(len(g)),
               "megapixels": float((g.height * g.width).median() / 1e6)}
        for ds, gd in g.groupby("dataset", sort=True):
            row[f"ms/MP {ds}"] = float(gd.ms_per_mp.median())
        rows.append(row)
    return pd.DataFrame(rows)


def render_table3(meta: dict, summary, per_frame, compare_paper: bool = False) -> Dict[str, str]:
    df = table3_frame(meta, summary, per_frame)
    mach = meta.get("machine", {})
    device = mach.get("cpu", "?")
    ds_cols = [c for c in df.columns if c.startswith("ms/MP ")]
    headers = ["method", "family", "time / MP (ms)", "frames"] + ds_cols
    body, bold = [], []
    for _, r in df.iterrows():
        cells = [r["method"], r["family"], fmt_num(r["ms_per_mp"]), str(r["frames"])] + [fmt_num(r[c]) for c in ds_cols]
        if compare_paper:
            pm = paper.METHOD_TO_PAPER.get(r["method"])
            cells.append(fmt_num(paper.TABLE3[pm]) if pm in paper.TABLE3 else "-")
        body.append(cells)
        bold.append(set())
    if compare_paper:
        headers = headers + ["paper (RTX 4090)"]
    if len(df):
        i = int(df.ms_per_mp.idxmin())
        bold[i] = {2}
    t = meta.get("timing", {})
    title = (f"Table III — time per megapixel of the confidence estimation alone (ms, median over frames; "
             f"{t.get('warmup', '?')} warm-up, {t.get('repeats', '?')} timed repeat(s) per frame) on {device}")
    foot = footer(meta) + [f"Timing excludes {t.get('excludes', 'file I/O')}. Threads: {mach.get('threads', {})}. "
                           f"onnxruntime providers available: {mach.get('onnxruntime_providers', [])}."]
    if compare_paper:
        foot.append("The 'paper (RTX 4090)' column is the PUBLISHED figure of the DDCV paper on a GPU, "
                    "not measured by confbench.")
    md = f"### {title}\n\n" + _md(headers, body, bold) + "\n\n" + "\n".join(f"> {l}" for l in foot) + "\n"
    tex = _tex(headers, body, bold, title) + "\n% " + "\n% ".join(foot) + "\n"
    return {"md": md, "tex": tex, "csv": df.to_csv(index=False, float_format="%.10g", lineterminator="\n")}


def write_tables(out, compare_paper: bool = False, dest=None) -> Dict[str, Path]:
    """Write tables/table2.{md,tex,csv} and tables/table3.{md,tex,csv}; return the paths."""
    from ..run import read_results

    out = Path(out)
    meta, pf, sm, _ = read_results(out)
    dest = Path(dest) if dest else out / "tables"
    written = {}
    suffix = "_compare" if compare_paper else ""
    for name, rend in (("table2", render_table2(meta, sm, compare_paper)),
                       ("table3", render_table3(meta, sm, pf, compare_paper))):
        for ext, text in rend.items():
            p = dest / f"{name}{suffix}.{ext}"
            atomic_write_text(p, text)
            written[f"{name}.{ext}"] = p
    return written
