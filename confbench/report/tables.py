"""Tables II and III from a saved results folder, as Markdown, LaTeX and CSV.

Table II: one row per (dataset, input network): input EPE (px), D1, coverage, frames evaluated,
one AUC column per method (in the configured order, display names such as DDCV, CCNN, LGC-Net,
O(1)/OTB; the CSV keeps the code names), optimal AUC. With the results folder at hand each AUC
carries its bootstrap interval over frames (``72.5 ± 3.1``: half-width of the 95 % percentile
interval; exact bounds in ``table2_intervals.csv``) and the best
(lowest: ``METRIC_INFO["auc"]["higher_is_better"]`` is False) entry per row is bold, marked †
when it is not significantly better than the runner-up (paired bootstrap over the same frames;
Wilcoxon p in the footer). Extra error criteria of the protocol get their own Table II
(``table2_<name>``). Rows whose input network may have been trained on the dataset are marked ‡.
Table III: time per megapixel (ms, median over frames) per method; methods of family
"precomputed" read files and are shown as "precomputed", never bold/best, never timed against
the paper. Every file carries ONE footer: protocol, relative-depth source (the words "relative
depth simulated from ground truth" when it was), machine, accepted overrides and failures.
LaTeX output is a ``tabular`` with booktabs rules; its first line states that it needs
``\\usepackage{booktabs}`` (and nothing else).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Dict, List, Optional

import numpy as np

from ..atomic import atomic_write_text
from ..results.folder import method_order
from ..results.statistics import best_two, extra_criteria
from . import paper
from .columns import code_name, training, weights

if TYPE_CHECKING:
    import pandas as pd

SIM_NOTE = "relative depth simulated from ground truth"
TRAINED_NOTE = "input network possibly trained on these frames"
DAGGER = "†"
DDAGGER = "‡"

#: display names of registry methods (tables and figures; CSVs keep the code names)
DISPLAY_NAMES = {"ddcv": "DDCV", "ddcv-ref": "DDCV (authors' variant)", "ccnn": "CCNN (trained here)",
                 "ccnn-official": "CCNN (official weights)", "lgc": "LGC-Net (trained here)",
                 "otb": "O(1)/OTB (trained here)", "sednet-head": "SEDNet head (trained here)", "sednet": "SEDNet (files)",
                 "precomputed": "precomputed", "onnx": "ONNX model", "optimal": "optimal"}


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


def _fmt_pm(est, half) -> str:
    """``est ± half`` with the half-width at the estimate's decimals."""
    s = fmt_num(est)
    if half is None or not math.isfinite(half) or s == "-":
        return s
    dec = len(s.split(".")[1]) if "." in s else 0
    return f"{s} ± {half:.{dec}f}"


def family(meta: dict, label: str) -> str:
    return (meta.get("methods", {}).get(label) or {}).get("family", "")


def display_name(meta: dict, label: str) -> str:
    """A method's name for people: the registry's display name (DDCV, LGC-Net, ...), upper-case
    acronyms for hand-crafted measures, or the user's own label when it differs from the code."""
    code = code_name(meta, label)
    if label != code:
        return label
    if code in DISPLAY_NAMES:
        return DISPLAY_NAMES[code]
    return code.upper() if family(meta, label) == "hand-crafted" else code


def reldepth_label(meta: dict) -> str:
    rd = meta.get("reldepth")
    if rd in (None, "none"):
        return "none"
    text = rd if isinstance(rd, str) else ", ".join(f"{k}={v}" for k, v in rd.items())
    if meta.get("reldepth_simulated"):
        text += f" — {SIM_NOTE.upper()}"
    return text


def dataset_adapter(meta: dict, label: str) -> Optional[str]:
    """The adapter name (kitti2015, middlebury, ...) of a dataset label of this run."""
    for d in (meta.get("config") or {}).get("datasets", []):
        if label in (d.get("label"), d.get("name")) or label == (d.get("label") or d.get("name")):
            return d.get("name")
    return None


def trained_on(meta: dict, ds_label: str, inp: str) -> Optional[str]:
    """The training note when input ``inp`` may have been trained on dataset ``ds_label``."""
    src = (meta.get("input_sources") or {}).get(inp) or {}
    names = src.get("possibly_trained_on") or []
    ad = dataset_adapter(meta, ds_label)
    if ad is not None and ad in names:
        return src.get("training_note") or f"'{inp}' lists {ad} among its training data"
    return None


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
    for o in meta.get("overrides") or []:
        lines.append(f"Override accepted: {o}")
    for f in meta.get("failures") or []:
        lines.append(f"Failure accepted (--keep-going): {f}")
    for w in meta.get("warnings") or []:
        lines.append(f"Warning: {w}")
    return lines


# ----------------------------------------------------------------------------- Table II


def _auc_col(criterion: Optional[str]) -> str:
    return "auc" if not criterion else f"auc_{criterion}"


def table2_frame(meta: dict, summary, criterion: Optional[str] = None, intervals=None) -> "pd.DataFrame":
    """Rows (dataset, input): input figures, frames evaluated, one AUC column per method label,
    optimal; with ``intervals`` also ``<label>_lo`` / ``<label>_hi`` columns (after the AUCs)."""
    import pandas as pd

    col = _auc_col(criterion)
    opt_col = "opt_auc" if not criterion else f"opt_auc_{criterion}"
    rows = []
    ok = summary[summary.n_frames > 0]
    methods = method_order(meta, [m for m in dict.fromkeys(ok.method) if m != "optimal"])
    for (ds, inp), g in ok.groupby(["dataset", "input"], sort=False):
        by = {r.method: r for r in g.itertuples()}
        first = next(iter(by.values()))
        row = {"dataset": ds, "input": inp, "input EPE": first.input_epe, "D1": first.input_d1,
               "coverage": first.coverage, "frames": int(by["optimal"].n_frames) if "optimal" in by else 0}
        for m in methods + ["optimal"]:
            r = by.get(m)
            v = getattr(r, col, np.nan) if r is not None else np.nan
            if m == "optimal" and r is not None and criterion:
                v = getattr(r, opt_col, v)
            row[m] = v
            if intervals is not None:
                iv = intervals.get((str(ds), str(inp), m), {})
                row[f"{m}_lo"], row[f"{m}_hi"] = iv.get("lo", np.nan), iv.get("hi", np.nan)
        rows.append(row)
    cols = ["dataset", "input", "input EPE", "D1", "coverage", "frames"] + methods + ["optimal"]
    if intervals is not None:
        cols += [f"{m}_{b}" for m in methods + ["optimal"] for b in ("lo", "hi")]
    return pd.DataFrame(rows, columns=cols)


def _md(headers, body, bold) -> str:
    out = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    for cells, b in zip(body, bold):
        out.append("| " + " | ".join(f"**{c}**" if i in b else c for i, c in enumerate(cells)) + " |")
    return "\n".join(out)


def _tex_escape(s: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"), ("#", r"\#"),
                 ("$", r"\$"), ("{", r"\{"), ("}", r"\}"), ("~", r"\textasciitilde{}"), ("^", r"\^{}")):
        s = s.replace(a, b)
    for a, b in (("±", r"$\pm$"), (DAGGER, r"$^\dagger$"), (DDAGGER, r"$^\ddagger$"), ("—", "--"),
                 ("σ", r"$\sigma$"), ("ε", r"$\varepsilon$")):
        s = s.replace(a, b)
    return s


def _tex(headers, body, bold, caption, foot) -> str:
    cols = "l" * 2 + "r" * (len(headers) - 2)
    out = ["% needs \\usepackage{booktabs} (\\toprule, \\midrule, \\bottomrule); nothing else",
           r"\begin{table}[t]", r"\centering", rf"\caption{{{_tex_escape(caption)}}}",
           rf"\begin{{tabular}}{{{cols}}}", r"\toprule", " & ".join(_tex_escape(h) for h in headers) + r" \\",
           r"\midrule"]
    for cells, b in zip(body, bold):
        out.append(" & ".join(rf"\textbf{{{_tex_escape(c)}}}" if i in b else _tex_escape(c)
                              for i, c in enumerate(cells)) + r" \\")
    out += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(out) + "\n% " + "\n% ".join(_tex_escape(l) for l in foot) + "\n"


def _interval_note(meta, intervals, sig_notes) -> List[str]:
    lines = []
    if intervals is not None:
        iv = next((v for v in intervals.values() if v.get("n_boot")), None)
        pooled = meta["protocol"].get("pooling") == "pooled"
        if iv is not None:
            nb = sorted({v["n_boot"] for v in intervals.values() if v.get("n_boot")})
            lines.append(f"± = half-width of the 95 % bootstrap percentile interval over frames "
                         f"({' or '.join(map(str, nb))} resamples, seed fixed; "
                         f"{'pooled curve recomputed per resample' if pooled else 'mean of per-frame AUCs'}); "
                         "exact bounds in table2_intervals.csv.")
        else:
            lines.append("No intervals: fewer than 2 frames per entry.")
    lines += sig_notes
    return lines


def _ties_note(meta: dict, summary) -> List[str]:
    """Which methods have tied confidences across density cuts (order-dependent under sort orders)."""
    if "ties_at_cuts" not in summary or meta["protocol"].get("thresholds", "prefix") != "prefix":
        return []
    t = summary[(summary.method != "optimal") & (summary.ties_at_cuts > 0)]
    if t.empty:
        return []
    names = ", ".join(sorted({display_name(meta, m) for m in t.method}))
    ties = meta["protocol"].get("ties", "exact")
    how = {"exact": "this table uses their expected value over tie orders (ties = exact)",
           "sort": "this table keeps them in pixel order (ties = sort), one arbitrary order",
           "numpy-argsort": ("this table uses numpy's default argsort order (ties = numpy-argsort), as SEDNet's "
                             "generate_statistic.py does: that number depends on the numpy version")}[ties]
    return [f"Ties: {names} have blocks of equal confidence cut by a density step, so a script that sorts "
            f"(SEDNet's unstable argsort) gets an order-dependent AUC for them; {how}."]


def weights_notes(meta: dict, methods) -> List[str]:
    """One line per method that ran weights: the model file, its sha256 and, if trained here, how."""
    out = []
    for m in methods:
        w = weights(meta, m)
        if w:
            t = training(meta, m)
            out.append(f"Weights of {display_name(meta, m)}: {w}" + (f"; {t}" if t else "") + ".")
    return out


def _auc_title(proto: dict, criterion: Optional[str]) -> str:
    scale = proto.get("scale", 100.0)
    if criterion:
        what = "D1" if criterion == "d1" else ("EPE" if criterion == "epe" else criterion.replace("bad", "bad-"))
    else:
        what = {"epe": "EPE", "d1": "D1"}.get(proto.get("metric", "epe"), f"bad-{proto.get('tau', 3):g}")
    return f"density-{what} AUC" + (f" x{scale:g}" if scale != 1 else " (fraction)")


def _cell(r, m, intervals) -> str:
    if intervals is None:
        return fmt_num(r[m])
    lo, hi = r.get(f"{m}_lo"), r.get(f"{m}_hi")
    half = (hi - lo) / 2 if lo is not None and hi is not None and np.isfinite(lo) and np.isfinite(hi) else None
    return _fmt_pm(r[m], half)


def _significance_mark(meta, r, methods, cells, sig, sig_notes, untested) -> None:
    """Mark the row's best entry † when the stored test does not show it beats the runner-up."""
    key = (str(r["dataset"]), str(r["input"]))
    if sig is None or key not in sig:
        return
    t = sig[key]
    if t.get("significant") or t["best"] not in methods:
        return
    cells[6 + methods.index(t["best"])] += f" {DAGGER}"
    if t.get("untested"):
        untested.append(f"{r['dataset']} / {r['input']}")
        return
    why = (f"paired bootstrap 95 % interval of the difference [{t['lo']:.3g}, {t['hi']:.3g}] "
           f"{'includes' if t['hi'] >= 0 else 'excludes'} 0, p = {t['p_boot']:.2g}; "
           f"Wilcoxon p = {t['p_wilcoxon']:.2g} (needs < 0.05); {t['n_frames']} frames")
    sig_notes.append(f"{DAGGER} {r['dataset']} / {r['input']}: {display_name(meta, t['best'])} is not "
                     f"significantly better than {display_name(meta, t['second'])} ({why}).")


def _paper_row(meta, r, methods) -> Optional[List[str]]:
    pd_ = paper.paper_dataset(str(r["dataset"]), dataset_adapter(meta, str(r["dataset"])))
    pi = paper.paper_input(str(r["input"]))
    if not (pd_ and pi and (pd_, pi) in paper.TABLE2):
        return None
    epe, aucs, opt = paper.TABLE2[(pd_, pi)]
    return ([f"paper: {pd_}", f"paper: {pi}", fmt_num(epe), "-", "-", "-"]
            + [fmt_num(aucs.get(paper.paper_method(code_name(meta, m)) or "", float("nan"))) for m in methods]
            + [fmt_num(opt)])


def _paper_notes(body) -> List[str]:
    notes = ["Rows starting with 'paper:' are the figures PUBLISHED in the DDCV paper "
             f"({paper.PAPER_CITATION}) on the full datasets with their networks and weights; "
             "they were not computed by confbench. Paper entries are matched through "
             "confbench/data/paper_mapping.csv (sednet-head and Middlebury 2001-2006 have none)."]
    if not any(c[0].startswith("paper:") for c in body):
        notes.append("No computed row matches a paper row (dataset KITTI/MiddEval3/ETH3D x input "
                     "SEDNet/Un-ViTAStereo/IGEV-Stereo/CREStereo); the paper's table follows.")
    return notes


def render_table2(meta: dict, summary, stats=None, compare_paper: bool = False, *,
                  criterion: Optional[str] = None) -> Dict[str, str]:
    """Table II as {"md", "md_table" (without the run's common footer), "tex", "csv",
    "intervals.csv"}: a pure function of the stored summary and statistics
    (:class:`~confbench.results.statistics.Statistics`, None: no intervals or † marks);
    ``criterion`` renders an extra criterion's AUCs."""
    col = _auc_col(criterion)
    intervals = stats.intervals.get(col) if stats is not None else None
    sig = stats.significance if stats is not None and not criterion else None
    paper_rows = compare_paper and not criterion
    df = table2_frame(meta, summary, criterion, intervals)
    methods = [c for c in df.columns if c not in ("dataset", "input", "input EPE", "D1", "coverage", "frames", "optimal")
               and not c.endswith(("_lo", "_hi"))]
    headers = ["dataset", "input network", "input EPE", "D1 %", "coverage %", "frames"] + \
              [display_name(meta, m) for m in methods] + ["optimal"]
    body, bold, sig_notes, trained_notes, untested = [], [], [], {}, []
    for _, r in df.iterrows():
        note = trained_on(meta, str(r["dataset"]), str(r["input"]))
        if note:
            trained_notes[str(r["input"])] = note
        cells = [str(r["dataset"]), str(r["input"]) + (f" {DDAGGER}" if note else ""), fmt_num(r["input EPE"]),
                 fmt_num(100 * r["D1"]), fmt_num(100 * r["coverage"]), str(r["frames"])]
        cells += [_cell(r, m, intervals) for m in methods] + [_cell(r, "optimal", intervals)]
        b, _ = best_two({m: r[m] for m in methods if isinstance(r[m], (int, float))})
        _significance_mark(meta, r, methods, cells, sig, sig_notes, untested)
        body.append(cells)
        bold.append({6 + methods.index(b)} if b else set())
        prow = _paper_row(meta, r, methods) if paper_rows else None
        if prow:
            body.append(prow)
            bold.append(set())
    title = (f"Table II — {_auc_title(meta['protocol'], criterion)} of confidence methods per input disparity "
             f"(lower is better; best per row in bold)")
    if untested:
        sig_notes.append(f"{DAGGER} no significance test possible (fewer than 2 common frames), so the best "
                         f"entry is not shown to beat the runner-up: {'; '.join(untested)}.")
    notes = _interval_note(meta, intervals, sig_notes) + _ties_note(meta, summary)
    notes += [f"{DDAGGER} {inp}: {TRAINED_NOTE} ({note})." for inp, note in trained_notes.items()]
    notes += weights_notes(meta, methods)
    if paper_rows:
        notes += _paper_notes(body)
    table = f"### {title}\n\n" + _md(headers, body, bold) + "\n\n"
    tail = "\n" + paper_table2_markdown() if paper_rows else ""
    main = df[[c for c in df.columns if not c.endswith(("_lo", "_hi"))]]
    res = {"md": table + "\n".join(f"> {l}" for l in footer(meta) + notes) + "\n" + tail,
           "md_table": table + "\n".join(f"> {l}" for l in notes) + "\n" + tail,
           "tex": _tex(headers, body, bold, title, footer(meta) + notes),
           "csv": main.to_csv(index=False, float_format="%.10g", lineterminator="\n")}
    if intervals is not None:
        res["intervals.csv"] = _intervals_csv(intervals)
    return res


def _intervals_csv(intervals) -> str:
    import pandas as pd

    iv = pd.DataFrame([{"dataset": k[0], "input": k[1], "method": k[2], **{f: v.get(f) for f in
                        ("est", "se", "lo", "hi", "n_boot", "n_frames")}} for k, v in intervals.items()])
    return iv.to_csv(index=False, float_format="%.10g", lineterminator="\n")


def paper_table2_markdown() -> str:
    h = ["dataset", "input network", "input EPE"] + paper.TABLE2_METHODS + ["optimal"]
    body, bold = [], []
    for (ds, inp), (epe, aucs, opt) in paper.TABLE2.items():
        body.append([ds, inp, fmt_num(epe)] + [fmt_num(aucs[m]) for m in paper.TABLE2_METHODS] + [fmt_num(opt)])
        b = min(paper.TABLE2_METHODS, key=lambda m: aucs[m])
        bold.append({3 + paper.TABLE2_METHODS.index(b)})
    return ("### Table II as PUBLISHED in the paper (not computed by confbench)\n\n" + _md(h, body, bold) + "\n")


# ----------------------------------------------------------------------------- Table III


def untimed(meta: dict, method: str, fam: str) -> Optional[str]:
    """Why a method has no time of its own: "precomputed" (reads files) or "input network" (reads
    maps the input network computed, e.g. PSMNet's softmax peak: its cost is the network's)."""
    if fam == "precomputed":
        return "precomputed"
    needs = (meta.get("methods", {}).get(method) or {}).get("needs") or []
    if any(str(n).startswith("aux:") for n in needs):
        return "input network"
    return None


def table3_frame(meta: dict, summary, per_frame) -> "pd.DataFrame":
    """One row per method label: family, median ms/MP over its timed frames (NaN for the
    "precomputed" family, which reads files), frames timed, median megapixels, ms/MP per dataset."""
    import pandas as pd

    ok = per_frame[(per_frame.status == "ok") & (per_frame.method != "optimal")]
    rows = []
    methods = method_order(meta, list(dict.fromkeys(ok.method)))
    for m in methods:
        g = ok[ok.method == m]
        fam = family(meta, m) or (str(g.family.iloc[0]) if "family" in g and len(g) else "")
        why = untimed(meta, m, fam)
        pre = why is not None
        row = {"method": m, "display": display_name(meta, m), "family": fam, "untimed": why or "",
               "ms_per_mp": np.nan if pre else float(g.ms_per_mp.median()), "frames_timed": 0 if pre else int(len(g)),
               "ms_per_mp_min": np.nan if pre else float(g.ms_per_mp.min()),
               "ms_per_mp_max": np.nan if pre else float(g.ms_per_mp.max()),
               "megapixels": float((g.height * g.width).median() / 1e6)}
        for ds, gd in g.groupby("dataset", sort=True):
            row[f"ms/MP {ds}"] = np.nan if pre else float(gd.ms_per_mp.median())
        rows.append(row)
    return pd.DataFrame(rows)


def render_table3(meta: dict, summary, per_frame, compare_paper: bool = False) -> Dict[str, str]:
    """Table III as {"md", "md_table" (without the run's common footer), "tex", "csv"}."""
    df = table3_frame(meta, summary, per_frame)
    mach = meta.get("machine", {})
    device = mach.get("cpu", "?")
    ds_cols = [c for c in df.columns if c.startswith("ms/MP ")]
    headers = ["method", "family", "time / MP (ms)", "min-max over frames", "frames timed"] + ds_cols
    body, bold = [], []
    for _, r in df.iterrows():
        pre = bool(r.get("untimed"))
        t = r["untimed"] if pre else fmt_num(r["ms_per_mp"])
        spread = "-" if pre else f"{fmt_num(r['ms_per_mp_min'])}-{fmt_num(r['ms_per_mp_max'])}"
        cells = [r["display"], r["family"], t, spread, str(r["frames_timed"])] + \
                [r["untimed"] if pre else fmt_num(r[c]) for c in ds_cols]
        if compare_paper:
            pm = paper.paper_method(code_name(meta, r["method"]))
            cells.append(fmt_num(paper.TABLE3[pm]) if pm in paper.TABLE3 and not pre else "-")
        body.append(cells)
        bold.append(set())
    if compare_paper:
        headers = headers + ["paper (RTX 4090)"]
    timed = df[df.untimed == ""] if len(df) else df
    if len(timed) and timed.ms_per_mp.notna().any():
        bold[int(timed.ms_per_mp.idxmin())] = {2}
    t = meta.get("timing", {})
    title = (f"Table III — time per megapixel of the confidence estimation alone (ms, median over frames; "
             f"{t.get('warmup', '?')} warm-up, {t.get('repeats', '?')} timed repeat(s) per frame) on {device}")
    foot = [f"Timing excludes {t.get('excludes', 'file I/O')}; first calls excluded: "
            f"{t.get('first_calls_excluded', 'not recorded (a run made before 2026-12-25)')}. "
            f"Isolation: {t.get('isolation', 'not recorded (other tasks may have computed beside a timed call)')}. "
            f"Threads: {mach.get('threads', {})}. "
             f"onnxruntime providers available: {mach.get('onnxruntime_providers', [])}.",
             "'frames timed' counts the (dataset, input, frame) evaluations whose time enters the median. "
             "Methods of family 'precomputed' read their maps from files, and methods marked 'input network' "
             "read maps the input network computed (its time is the network's): they are not timed, not compared."]
    if compare_paper:
        foot.append("The 'paper (RTX 4090)' column is the PUBLISHED figure of the DDCV paper on a GPU, "
                    "not measured by confbench.")
    table = f"### {title}\n\n" + _md(headers, body, bold) + "\n\n"
    return {"md": table + "\n".join(f"> {l}" for l in footer(meta) + foot) + "\n",
            "md_table": table + "\n".join(f"> {l}" for l in foot) + "\n",
            "tex": _tex(headers, body, bold, title, footer(meta) + foot),
            "csv": df.to_csv(index=False, float_format="%.10g", lineterminator="\n")}


def render_tables(meta: dict, sm, pf, stats=None, compare_paper: bool = False) -> Dict[str, Dict[str, str]]:
    """Every table of a run, each rendered once: ``{"table2": {...}, "table2_<c>": {...}, "table3": {...},
    "tables": {"md": all tables with ONE footer at the end}}``."""
    rendered = {"table2": render_table2(meta, sm, stats, compare_paper)}
    for c in extra_criteria(meta):
        rendered[f"table2_{c}"] = render_table2(meta, sm, stats, criterion=c)
    rendered["table3"] = render_table3(meta, sm, pf, compare_paper)
    parts = [r["md_table"] for r in rendered.values()]
    rendered["tables"] = {"md": "\n".join(parts) + "\n" + "\n".join(f"> {l}" for l in footer(meta)) + "\n"}
    return rendered


def write_tables(out, compare_paper: bool = False, dest=None):
    """Write tables/table2.{md,tex,csv}, table2_<criterion>.* per extra criterion,
    table3.{md,tex,csv} (each with one footer) and tables.md (all tables, one footer), from the
    stored results and statistics; returns ``(paths, rendered)``."""
    from ..results import read_results, read_statistics

    out = Path(out)
    meta, pf, sm, _ = read_results(out)
    rendered = render_tables(meta, sm, pf, read_statistics(out), compare_paper)
    dest = Path(dest) if dest else out / "tables"
    written = {}
    suffix = "_compare" if compare_paper else ""
    for name, rend in rendered.items():
        for ext, text in rend.items():
            if ext == "md_table":
                continue
            p = dest / (f"{name}{suffix}_{ext}" if ext == "intervals.csv" else f"{name}{suffix}.{ext}")
            atomic_write_text(p, text)
            written[f"{name}.{ext}"] = p
    return written, rendered
