"""The paper-shaped Table II (`confbench table RUN --paper`): each column is the method it names
(official CCNN first, SEDNet '-' without SEDNet's own maps, the head trained here never under
"SEDNet"), weights in the notes, one decimal rule per column, significance marks only where a
test could reach significance, LaTeX that compiles, nothing written into the run folder."""
import shutil
import stat
import subprocess
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest

from confbench.cli import main
from confbench.errors import ConfigError
from confbench.report.columns import paper_columns
from confbench.report.console import console_table2
from confbench.report.paper_table import MIN_TEST_FRAMES, column_decimals, paper_table, render_paper_table

SHA = {"ccnn": "006e5a83" + "0" * 56, "ccnn-official": "11765949" + "1" * 56, "sednet-head": "3825c547" + "2" * 56}


def _meta():
    ccnn_prov = {"iterations": 67451, "trained_on": ["a", "b", "c"], "paper_training": "KITTI 2012 frames 0-19",
                 "schedule": {"fraction_reached": 0.1133, "target_iterations": 595140}}
    return {
        "protocol": {"name": "default", "metric": "epe", "scale": 100.0, "pooling": "pooled"},
        "protocol_text": "Protocol 'default': test.",
        "method_order": ["ccnn", "ccnn-official", "sednet-head", "ddcv", "da"],
        "methods": {"ccnn": {"name": "ccnn", "family": "learned-onnx", "model_path": "confbench/models/ccnn.onnx",
                             "model_sha256": SHA["ccnn"], "model_provenance": ccnn_prov},
                    "ccnn-official": {"name": "ccnn-official", "family": "learned-onnx",
                                      "model_path": "ccnn-official.onnx in the local model cache",
                                      "model_sha256": SHA["ccnn-official"]},
                    "sednet-head": {"name": "sednet-head", "family": "learned-onnx", "model_sha256": SHA["sednet-head"],
                                    "model_path": "confbench/models/sednet_head.onnx", "model_iterations": 18171,
                                    "model_training_frames": ["x", "y"]},
                    "ddcv": {"name": "ddcv", "family": "prior-guided"},
                    "da": {"name": "da", "family": "hand-crafted"}},
        "config": {"datasets": [{"name": "kitti2015", "label": "KITTI 2015"}]},
        "reldepth_simulated": True, "machine": {"cpu": "test cpu"}, "timing": {},
    }


def _summary(n_frames=3):
    rows = []
    for inp, scale in (("sgbm", 1.0), ("igev", 0.123)):
        for m, auc in (("optimal", 20.0), ("ccnn", 70.0), ("ccnn-official", 60.5), ("sednet-head", 50.25),
                       ("ddcv", 65.0), ("da", 90.0)):
            rows.append({"dataset": "KITTI 2015", "input": inp, "method": m, "n_frames": n_frames, "auc": auc * scale,
                         "opt_auc": 20.0 * scale, "input_epe": 1.234 * scale, "input_d1": 0.05, "coverage": 1.0})
    return pd.DataFrame(rows)


def _stats(n_frames):
    sig = {("KITTI 2015", inp): {"best": "ccnn-official", "second": "ddcv", "significant": False,
                                 "n_frames": n_frames, "p_boot": 0.4, "p_wilcoxon": 0.5, "lo": -1, "hi": 1}
           for inp in ("sgbm", "igev")}
    return SimpleNamespace(significance=sig, intervals={}, level=0.95)


def test_each_column_is_the_method_it_names():
    meta = _meta()
    cols = {c.title: c for c in paper_columns(meta, list(meta["methods"]), keep_empty=True)}
    assert [c for c in cols] == ["CCNN", "LGC", "OTB", "SEDNet", "DDCV"]
    assert cols["CCNN"].label == "ccnn-official" and "sha256 11765949" in cols["CCNN"].note
    assert cols["SEDNet"].label is None and "sednet-head" in cols["SEDNet"].note and "not SEDNet" in cols["SEDNet"].note
    assert cols["LGC"].label is None
    # without the official weights the CCNN column is the one trained here, and says how it was trained
    no_official = [m for m in meta["methods"] if m != "ccnn-official"]
    c = paper_columns(meta, no_official)[0]
    assert c.label == "ccnn" and "trained here: 67,451 iterations, 11.3 % of the official schedule" in c.note
    assert "ccnn.onnx sha256 006e5a83" in c.note


def test_console_and_paper_table_keep_the_head_out_of_sednet():
    meta, sm = _meta(), _summary()
    text = console_table2(meta, sm)
    head = text.splitlines()[1].split()
    assert head[:8] == ["dataset", "/", "input", "EPE", "CCNN", "LGC", "OTB", "SEDNet"]
    row = text.splitlines()[2].split()
    assert row[5:11] == ["60.5", "-", "-", "-", "65.0", "50.2*"] and "sednet-head" in row   # CCNN = ccnn-official
    assert "SEDNet: - (no SEDNet sigma maps; sednet-head is not SEDNet)" in " ".join(text.split())
    md = render_paper_table(meta, sm)
    table_rows = [line for line in md.splitlines() if line.startswith("| KITTI")]
    assert all(line.split(" | ")[6] == "-" for line in table_rows)            # SEDNet column
    assert "50.2" not in "".join(table_rows)                                     # the head is not in it


def test_one_decimal_rule_per_column():
    assert column_decimals([60.5, 7.44]) == 1 and column_decimals([0.0429, 0.05]) == 4 and column_decimals([1.2]) == 2
    t = paper_table(_meta(), _summary())
    for j in range(2, len(t["headers"])):
        decs = {len(r[j].strip("*†").split(".")[1]) if "." in r[j] else 0 for r in t["rows"] if r[j] != "-"}
        assert len(decs) <= 1, (t["headers"][j], [r[j] for r in t["rows"]])


@pytest.mark.parametrize("n", [2, MIN_TEST_FRAMES])
def test_significance_marks_only_where_a_test_could_reach_it(n):
    t = paper_table(_meta(), _summary(n), _stats(n))
    marked = any("†" in c for r in t["rows"] for c in r)
    few = any("too few frames for a test" in x for x in t["notes"])
    assert marked == (n >= MIN_TEST_FRAMES) and few == (n < MIN_TEST_FRAMES)
    # the smallest two-sided Wilcoxon p with n frames is 2 / 2^n: below 0.05 from n = 6 on
    assert 2 / 2 ** (MIN_TEST_FRAMES - 1) > 0.05 > 2 / 2 ** MIN_TEST_FRAMES


def test_methods_selection_and_unknown_method():
    md = render_paper_table(_meta(), _summary(), methods=["ddcv", "da"])
    assert "| dataset | input network | EPE | DDCV | DA | optimal |" in md
    with pytest.raises(ConfigError, match="nope"):
        render_paper_table(_meta(), _summary(), methods=["nope"])


def test_tex_has_booktabs_notes_as_text_and_no_table_number():
    tex = render_paper_table(_meta(), _summary(), fmt="tex")
    assert r"\toprule" in tex and r"\bottomrule" in tex and "Table II" not in tex
    after = tex.split(r"\end{tabular}")[1]
    assert r"\footnotesize" in after and r"\texttt{ccnn-official}" in after and "\n%" not in after
    assert "SIMULATED" in after


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    from synth import make_folder_dataset

    root = make_folder_dataset(tmp_path_factory.mktemp("synth"), n=2)
    out = tmp_path_factory.mktemp("runs") / "run"
    assert main(["run", "--dataset", "folder", "--root", str(root), "--inputs", "sgbm", "--methods", "da,ddcv",
                 "--reldepth", "simulated", "--out", str(out), "--quiet", "--no-plots", "--warmup", "0"]) == 0
    return out


def _read_only(path: Path):
    for p in [path, *path.rglob("*")]:
        p.chmod(p.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


def test_table_reads_a_read_only_run_and_writes_only_out(run_folder, tmp_path, capsys):
    ro = tmp_path / "ro"
    shutil.copytree(run_folder, ro)
    _read_only(ro)
    before = sorted(p.relative_to(ro) for p in ro.rglob("*"))
    assert main(["table", str(ro), "--paper"]) == 0
    assert "| dataset | input network | EPE | CCNN |" in capsys.readouterr().out
    out = tmp_path / "t.tex"
    assert main(["table", str(ro), "--paper", "--format", "tex", "--out", str(out)]) == 0
    assert out.read_text().startswith("% needs \\usepackage{booktabs}")
    assert main(["table", str(ro)]) == 0
    assert sorted(p.relative_to(ro) for p in ro.rglob("*")) == before


def test_tex_compiles_with_pdflatex(run_folder, tmp_path):
    if shutil.which("pdflatex") is None:
        pytest.skip("pdflatex not installed (Debian: texlive-latex-recommended)")
    assert main(["table", str(run_folder), "--paper", "--format", "tex", "--out", str(tmp_path / "t.tex")]) == 0
    (tmp_path / "doc.tex").write_text("\\documentclass{article}\n\\usepackage{booktabs}\n\\begin{document}\n"
                                      "\\input{t.tex}\n\\end{document}\n")
    r = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "doc.tex"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout[-2000:]
    assert (tmp_path / "doc.pdf").stat().st_size > 1000
