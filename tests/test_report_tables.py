"""Table rendering from synthetic results (no run): display names, configured order, precomputed
methods in Table III, footers with overrides/failures, inputs possibly trained on the dataset,
paper mapping (sednet-head is not the paper's SEDNet, Middlebury 2001-2006 is not MiddEval3)."""
import numpy as np
import pandas as pd

from confbench.report import paper
from confbench.report.tables import display_name, render_table2, render_table3, table3_frame


def _meta():
    return {
        "protocol": {"name": "default", "metric": "epe", "scale": 100.0, "pooling": "pooled"},
        "protocol_text": "Protocol 'default': test.",
        "method_order": ["otb", "ddcv", "sednet", "sednet-head", "da"],
        "methods": {"ddcv": {"name": "ddcv", "family": "prior-guided"},
                    "otb": {"name": "otb", "family": "learned-onnx"},
                    "sednet": {"name": "sednet", "family": "precomputed"},
                    "sednet-head": {"name": "sednet-head", "family": "learned-onnx"},
                    "da": {"name": "da", "family": "hand-crafted"}},
        "config": {"datasets": [{"name": "kitti2015", "label": "KITTI 2015"},
                                {"name": "middlebury-legacy", "label": "Midd 2006"}]},
        "input_sources": {"IGEV": {"possibly_trained_on": ["kitti2015"], "training_note": "fine-tuned on KITTI 2015"}},
        "overrides": ["--no-sanity-check: pred 'IGEV' accepted with values 8x the GT"],
        "failures": ["da failed on KITTI 2015/000001: ValueError: boom"],
        "machine": {"cpu": "test cpu"}, "timing": {"warmup": 1, "repeats": 1},
    }


def _summary():
    rows = []
    for ds in ("KITTI 2015", "Midd 2006"):
        for m, auc in (("optimal", 20.0), ("otb", 70.0), ("ddcv", 60.0), ("sednet", 65.0), ("sednet-head", 62.0), ("da", 90.0)):
            rows.append({"dataset": ds, "input": "IGEV", "method": m, "n_frames": 3, "auc": auc, "opt_auc": 20.0,
                         "input_epe": 1.0, "input_d1": 0.05, "coverage": 1.0})
    return pd.DataFrame(rows)


def _per_frame():
    rows = []
    for m, t in (("otb", 50.0), ("ddcv", 9.0), ("sednet", 0.01), ("sednet-head", 3.0), ("da", 1.0)):
        for f in range(3):
            rows.append({"dataset": "KITTI 2015", "input": "IGEV", "frame": f"{f:06d}", "method": m,
                         "family": _meta()["methods"][m]["family"], "status": "ok", "ms_per_mp": t,
                         "height": 100, "width": 100, "auc": 1.0})
    return pd.DataFrame(rows)


def test_display_names_and_configured_order():
    meta = _meta()
    assert [display_name(meta, m) for m in ("ddcv", "otb", "sednet-head", "da")] == \
        ["DDCV", "O(1)/OTB (trained here)", "SEDNet head (trained here)", "DA"]
    md = render_table2(meta, _summary())["md"]
    header = [l for l in md.splitlines() if l.startswith("| dataset")][0]
    assert header.index("O(1)/OTB (trained here)") < header.index("DDCV") < header.index("SEDNet (files)") < header.index("DA")
    csv = render_table2(meta, _summary())["csv"]
    assert csv.splitlines()[0].split(",")[6:] == ["otb", "ddcv", "sednet", "sednet-head", "da", "optimal"]


def test_footers_overrides_failures_and_trained_marker():
    md = render_table2(_meta(), _summary())["md"]
    assert "Override accepted: --no-sanity-check" in md and "Failure accepted (--keep-going): da failed" in md
    rows = [l for l in md.splitlines() if l.startswith("| KITTI 2015") or l.startswith("| Midd 2006")]
    assert "IGEV ‡" in rows[0] and "‡" not in rows[1]
    assert "input network possibly trained on these frames" in md and "fine-tuned on KITTI 2015" in md
    assert md.count("Protocol 'default'") == 1


def test_table3_precomputed_not_timed_not_best():
    meta = _meta()
    df = table3_frame(meta, _summary(), _per_frame())
    pre = df[df.method == "sednet"].iloc[0]
    assert np.isnan(pre.ms_per_mp) and pre.frames_timed == 0
    t3 = render_table3(meta, _summary(), _per_frame(), compare_paper=True)["md"]
    line = [l for l in t3.splitlines() if l.startswith("| SEDNet (files)")][0]
    assert "precomputed" in line and "**" not in line and line.rstrip(" |").endswith("-")
    best = [l for l in t3.splitlines() if "**" in l]
    assert len(best) == 1 and best[0].startswith("| DA ")           # fastest TIMED method
    assert "frames timed" in t3


def test_paper_mapping():
    assert paper.paper_method("sednet-head") is None and paper.paper_method("sednet") == "SEDNet"
    assert paper.paper_dataset("Midd 2006", "middlebury-legacy") is None
    assert paper.paper_dataset("MiddEval3 Q", "middlebury") == "Middlebury"
    md = render_table2(_meta(), _summary(), compare_paper=True)["md"]
    paper_rows = [l for l in md.splitlines() if l.startswith("| paper: ")]
    assert len(paper_rows) == 1 and "paper: KITTI" in paper_rows[0]   # no MiddEval3 row beside Midd 2006
    cells = [c.strip() for c in paper_rows[0].strip("|").split("|")]
    # columns otb, ddcv, sednet, sednet-head, da: the head gets no paper figure
    assert cells[6:11] == ["79.5", "69.0", "66.8", "-", "-"]
    assert len(paper.TABLE2) == 12 and paper.TABLE3["DDCV"] == 9.13
