"""``confbench compare RUN_A RUN_B ...``: the same methods across saved runs, with differences.

Entries are matched on (dataset, input, method) (``match="entry"``) or on the method alone
(``match="method"``: each run must then hold one (dataset, input) pair, e.g. runs that differ in
their dataset or prior). For every run after the first the table shows its AUC and the difference
to the FIRST run with a 95 % interval:

* same protocol and common frames: paired bootstrap over the common frames (same draws for both
  runs; per-image protocols: per-frame AUC differences; pooled: both pooled curves recomputed per
  draw from the saved pixels), labelled "paired";
* otherwise (different frames or, when allowed, different protocols): the runs are independent
  and the interval is the normal approximation ``d ± 1.96 sqrt(se_A² + se_B²)`` of their own
  bootstrap standard errors, labelled "independent".

Runs whose protocols differ are refused unless ``allow_protocol_mismatch`` (the numbers would
not measure the same thing); the differing fields are named.
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from ..errors import ConfigError
from ..metrics.protocol import Protocol
from ..metrics.stats import DEFAULT_BOOT, DEFAULT_SEED, paired_bootstrap
from ..results import read_run_json
from ..results.statistics import auc_intervals, frames_of
from .tables import _fmt_pm, display_name, fmt_num, reldepth_label


def _load(run) -> dict:
    from ..results import read_results

    meta, pf, sm, _ = read_results(run)
    return {"path": Path(run), "name": Path(run).name, "meta": meta, "pf": pf, "sm": sm,
            "protocol": Protocol.from_dict(meta["protocol"])}


def protocol_differences(a: Protocol, b: Protocol) -> List[str]:
    da, db = a.to_dict(), b.to_dict()
    return [f"{k}: {da[k]!r} vs {db[k]!r}" for k in da if k != "name" and da[k] != db.get(k)]


def _entries(r: dict, match: str) -> Dict[tuple, tuple]:
    sm = r["sm"][r["sm"].n_frames > 0]
    out = {}
    if match == "method":
        pairs = sorted({(str(a), str(b)) for a, b in zip(sm.dataset, sm.input)})
        if len(pairs) != 1:
            raise ConfigError(f"{r['path']}: --match method needs one (dataset, input) per run, this run has "
                              f"{len(pairs)} ({', '.join('/'.join(p) for p in pairs[:4])}); use --match entry")
    for row in sm.itertuples():
        key = (str(row.method),) if match == "method" else (str(row.dataset), str(row.input), str(row.method))
        out[key] = (str(row.dataset), str(row.input), str(row.method))
    return out


def _paired(ra: dict, rb: dict, ea: tuple, eb: tuple, n_boot: int, seed: int) -> Optional[dict]:
    p = ra["protocol"]
    pfa, pfb = ra["pf"], rb["pf"]

    def per_frame(pf, e):
        s = pf[(pf.dataset == e[0]) & (pf.input == e[1]) & (pf.method == e[2]) & (pf.status == "ok")]
        return s.set_index("frame").auc

    fa, fb = per_frame(pfa, ea), per_frame(pfb, eb)
    common = sorted(set(fa.index.astype(str)) & set(fb.index.astype(str)))
    if len(common) < 2 or ea[0] != eb[0]:
        return None
    fa.index, fb.index = fa.index.astype(str), fb.index.astype(str)
    if p.pooling == "per-image":
        r = paired_bootstrap(fb[common].to_numpy(float), fa[common].to_numpy(float), None, n_boot, seed)
    else:
        pa = dict(frames_of(ra["path"], *ea, read_run_json(ra["path"]))[0])
        pb = dict(frames_of(rb["path"], *eb, read_run_json(rb["path"]))[0])
        fr = [f for f in common if f in pa and f in pb]
        if len(fr) < 2:
            return None
        r = paired_bootstrap([pb[f] for f in fr], [pa[f] for f in fr], p, n_boot, seed)
    r["kind"] = f"paired, {len(common)} frames"
    return r


def compare_runs(runs: Sequence, allow_protocol_mismatch: bool = False, match: str = "entry",
                 n_boot: int = DEFAULT_BOOT, seed: int = DEFAULT_SEED) -> Dict[str, str]:
    """{"md", "csv"} comparing ``runs`` (results folders; the first is the reference)."""
    import pandas as pd

    if len(runs) < 2:
        raise ConfigError("compare needs at least two results folders")
    if match not in ("entry", "method"):
        raise ConfigError(f"--match must be 'entry' or 'method', not {match!r}")
    R = [_load(r) for r in runs]
    names = [r["name"] for r in R]
    for i, r in enumerate(R):
        if names.count(r["name"]) > 1:
            r["name"] = f"{i + 1}:{r['name']}"
    same_protocol = True
    for r in R[1:]:
        diff = protocol_differences(R[0]["protocol"], r["protocol"])
        if diff:
            same_protocol = False
            if not allow_protocol_mismatch:
                raise ConfigError(f"{r['path']} uses a different protocol than {R[0]['path']} ({'; '.join(diff[:4])}); "
                                  "its AUCs do not measure the same thing: pass --allow-protocol-mismatch to "
                                  "compare anyway")
    ivs = [auc_intervals(r["path"], r["meta"], r["pf"], r["sm"], n_boot, seed) for r in R]
    ents = [_entries(r, match) for r in R]
    keys = [k for k in ents[0] if any(k in e for e in ents[1:])]
    if not keys:
        raise ConfigError("the runs share no (dataset, input, method) entry; try --match method")
    rows, body = [], []
    for k in keys:
        e0 = ents[0][k]
        iv0 = ivs[0].get(e0, {})
        row = {"key": " / ".join(k), "method": e0[2]}
        cells = [" / ".join(k[:-1]) if len(k) > 1 else "", display_name(R[0]["meta"], e0[2]),
                 _fmt_pm(iv0.get("est"), _half(iv0))]
        row[f"auc[{R[0]['name']}]"] = iv0.get("est", np.nan)
        for i, r in enumerate(R[1:], 1):
            e = ents[i].get(k)
            if e is None:
                cells += ["-", "-"]
                continue
            iv = ivs[i].get(e, {})
            d = iv.get("est", np.nan) - iv0.get("est", np.nan)
            t = _paired(R[0], r, e0, e, n_boot, seed) if same_protocol else None
            if t is not None:
                lo, hi, kind = t["lo"], t["hi"], t["kind"]
            else:
                se = np.sqrt(iv.get("se", np.nan) ** 2 + iv0.get("se", np.nan) ** 2)
                lo, hi, kind = d - 1.96 * se, d + 1.96 * se, "independent"
            cells += [_fmt_pm(iv.get("est"), _half(iv)),
                      f"{d:+.3g} [{fmt_num(lo)}, {fmt_num(hi)}] ({kind})" if np.isfinite(d) else "-"]
            row.update({f"auc[{r['name']}]": iv.get("est", np.nan), f"diff[{r['name']}]": d,
                        f"diff_lo[{r['name']}]": lo, f"diff_hi[{r['name']}]": hi, f"diff_kind[{r['name']}]": kind})
        rows.append(row)
        body.append(cells)
    headers = ["dataset / input" if match == "entry" else "", "method", f"AUC {R[0]['name']}"]
    for r in R[1:]:
        headers += [f"AUC {r['name']}", f"{r['name']} − {R[0]['name']} [95 % interval]"]
    md = ["### Comparison of runs (reference: the first)", "",
          "| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    md += ["| " + " | ".join(c) + " |" for c in body]
    md += [""]
    for r in R:
        m = r["meta"]
        ds = ", ".join(sorted({str(x) for x in r["sm"].dataset}))
        md.append(f"> {r['name']}: protocol '{r['protocol'].name}', prior {reldepth_label(m)}, datasets {ds}, "
                  f"confbench git {m.get('git') or 'unknown'}.")
    md.append(f"> {R[0]['meta'].get('protocol_text', '')}")
    if not same_protocol:
        md.append("> WARNING: the runs use DIFFERENT protocols (accepted with --allow-protocol-mismatch): "
                  + "; ".join(protocol_differences(R[0]["protocol"], R[1]["protocol"])[:6]))
    md.append(f"> AUC ± = half-width of each run's 95 % bootstrap interval over frames ({n_boot} resamples). "
              "Differences: paired bootstrap over common frames where the runs share protocol and frames, "
              "else the normal approximation from the two runs' bootstrap standard errors (independent).")
    return {"md": "\n".join(md) + "\n", "csv": pd.DataFrame(rows).to_csv(index=False, float_format="%.10g",
                                                                         lineterminator="\n")}


def _half(iv: dict):
    lo, hi = iv.get("lo"), iv.get("hi")
    if lo is None or hi is None or not (np.isfinite(lo) and np.isfinite(hi)):
        return None
    return (hi - lo) / 2
