"""`confbench compare`: the same methods across saved runs, differences with intervals, protocol
mismatch refused unless allowed."""
import pandas as pd
import pytest

from confbench.cli import main
from confbench.report.compare import compare_runs
from confbench.results.csvread import read_results_csv


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("cmp")
    common = ["run", "--dataset", "sample", "--limit", "3", "--inputs", "sgbm", "--methods", "da,med",
              "--reldepth", "none", "--quiet", "--no-plots"]
    a, b, c = base / "A", base / "B", base / "C"
    assert main(common + ["--out", str(a)]) == 0
    assert main(common + ["--out", str(b), "--param", "da.radius=1"]) == 0
    assert main(common + ["--out", str(c), "--holes", "fill"]) == 0
    return a, b, c


def test_compare_two_runs(runs, capsys):
    a, b, _ = runs
    assert main(["compare", str(a), str(b), "--format", "csv", "--n-boot", "200"]) == 0
    from io import StringIO

    df = pd.read_csv(StringIO(capsys.readouterr().out))
    sa, sb = pd.read_csv(a / "summary.csv"), pd.read_csv(b / "summary.csv")
    for m in ("da", "med", "optimal"):
        row = df[df.method == m].iloc[0]
        want = sb[sb.method == m].auc.iloc[0] - sa[sa.method == m].auc.iloc[0]
        assert row["diff[B]"] == pytest.approx(want, abs=1e-9)
        assert row["diff_lo[B]"] <= row["diff[B]"] + 1e-12 <= row["diff_hi[B]"] + 2e-12
        assert row["diff_kind[B]"].startswith("paired")
    # med does not depend on da's radius: identical in both runs, zero-width interval
    med = df[df.method == "med"].iloc[0]
    assert med["diff[B]"] == 0 and med["diff_lo[B]"] == med["diff_hi[B]"] == 0
    da = df[df.method == "da"].iloc[0]
    assert da["diff[B]"] != 0


def test_compare_refuses_different_protocols(runs, capsys):
    a, _, c = runs
    assert main(["compare", str(a), str(c)]) == 1
    err = capsys.readouterr().err
    assert "different protocol" in err and "holes" in err and "--allow-protocol-mismatch" in err
    res = compare_runs([a, c], allow_protocol_mismatch=True, n_boot=100)
    assert "DIFFERENT protocols" in res["md"] and "independent" in res["md"]


def test_compare_needs_two_runs(runs, capsys):
    a, _, _ = runs
    assert main(["compare", str(a)]) == 1
    assert "at least two" in capsys.readouterr().err


def test_compare_cells_says_whether_two_folders_are_equal_apart_from_timings(runs, tmp_path, capsys):
    import shutil

    a, b, _ = runs
    copy = tmp_path / "A2"
    shutil.copytree(a, copy)
    pf = read_results_csv(copy / "per_frame.csv")   # its floats exact (pandas < 3.1: not by default)
    pf["time_ms"] = pf["time_ms"] * 2          # timings may differ
    pf.to_csv(copy / "per_frame.csv", index=False, float_format="%.17g")
    assert main(["compare", str(a), str(copy), "--cells"]) == 0
    out = capsys.readouterr().out
    assert "equal in every non-timing cell" in out and "per_frame.csv identical" in out
    assert main(["compare", str(a), str(b), "--cells"]) == 0   # da.radius differs: its cells move
    out = capsys.readouterr().out
    assert "NOT equal" in out and "per_frame.csv DIFFERS" in out and "differing cells" in out
