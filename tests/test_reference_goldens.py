"""The `laf` and `sednet` presets equal the field's own scripts, run for real (issue #22).

tests/golden/reference_scripts/ holds the output files of LAF-Net's ``evaluate.py`` and SEDNet's
``generate_statistic.py`` (github.com/lly00412/SEDNet; the scripts are never committed), run
unmodified on the small inputs stored beside them (``inputs.npz``), and PROVENANCE.md (commit,
command, versions); benchmarks/reference_checks/make_goldens.py regenerates them (needs torch).
Here confbench evaluates the same inputs through ``confbench.evaluate`` (the run's path) and must
print what the scripts printed, to the digits they print.
"""
import re
from pathlib import Path

import numpy as np
import pytest

import confbench as cb
from confbench.metrics.protocol import get_protocol

GOLD = Path(__file__).resolve().parent / "golden" / "reference_scripts"
METHODS = ("da", "med", "var", "ddcv")
FIDS = ("f000", "f001")


@pytest.fixture(scope="module")
def z():
    return np.load(GOLD / "inputs.npz")


def test_provenance_names_repository_commit_command_and_versions():
    text = (GOLD / "PROVENANCE.md").read_text()
    assert "github.com/lly00412/SEDNet" in text and re.search(r"commit [0-9a-f]{40}", text)
    assert "python -m LAF.evaluate" in text and "--uncert" in text and "numpy 2." in text and "torch" in text
    assert sorted(p.name for p in GOLD.glob("*.txt")) == sorted(
        [f"laf_{m}.txt" for m in METHODS] + [f"sednet_{m}.txt" for m in METHODS]
        + [f"poggi_{m}.txt" for m in METHODS] + [f"poggi_{m}_log.txt" for m in METHODS])
    assert "github.com/mattpoggi/self-adapting-confidence" in text


def _digits(s: str) -> float:
    """Half a unit of the last printed digit."""
    return 0.5 * 10.0 ** -len(s.split(".")[1]) if "." in s else 0.5


@pytest.mark.parametrize("m", METHODS)
def test_laf_preset_equals_evaluate_py(z, m):
    out = (GOLD / f"laf_{m}.txt").read_text()
    per = re.findall(r"^AUC ([0-9.]+)$", out, re.M)
    avg = re.search(r"^Avg\. AUC: ([0-9.]+)$", out, re.M).group(1)
    opt = re.search(r"^Opt\. AUC: ([0-9.]+)$", out, re.M).group(1)
    assert len(per) == len(FIDS)
    conf = lambda f: z[f"{f}/conf/{m}"]  # noqa: E731
    r = cb.evaluate([z[f"{f}/disp"] for f in FIDS], [z[f"{f}/gt"] for f in FIDS], [conf(f) for f in FIDS],
                    protocol="laf")
    assert abs(r["auc"] - float(avg)) <= _digits(avg) + 1e-9, (r["auc"], avg)
    assert abs(r["opt_auc"] - float(opt)) <= _digits(opt) + 1e-9, (r["opt_auc"], opt)
    for f, s in zip(FIDS, per):   # and every image on its own (the script prints 2 decimals)
        one = cb.evaluate(z[f"{f}/disp"], z[f"{f}/gt"], conf(f), protocol="laf")
        assert abs(one["auc"] - float(s)) <= _digits(s) + 1e-9, (f, one["auc"], s)


def _sednet_table(text):
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.split("|")[1:-1]]
        if len(cells) >= 3:
            rows.setdefault(cells[0], cells[1:])
    return rows


@pytest.mark.parametrize("m", METHODS)
def test_sednet_preset_equals_generate_statistic_py(z, m):
    text = (GOLD / f"sednet_{m}.txt").read_text()
    rows = _sednet_table(text)
    s_auc, s_d1, s_r = rows["s"][:3]
    opt_auc = rows["gt_error"][0]
    frames = ([z[f"{f}/disp"] for f in FIDS], [z[f"{f}/gt"] for f in FIDS], [z[f"{f}/sednet_negS/{m}"] for f in FIDS])
    p = get_protocol("sednet", holes="zero", ties="numpy-argsort", uncertainty_stats=True)
    r = cb.evaluate(*frames, protocol=p)
    # the script averages in float32: its AUC agrees to ~1e-5 AUC points, not to its 15 printed digits
    assert r["auc"] == pytest.approx(float(s_auc), abs=2e-5), (r["auc"], s_auc)
    assert r["opt_auc"] == pytest.approx(float(opt_auc), abs=2e-5)
    assert r["auc_d1"] == pytest.approx(float(s_d1), abs=2e-5), (r["auc_d1"], s_d1)
    assert abs(r["pearson"] - float(s_r)) <= _digits(s_r) + 1e-9
    mean, std = re.search(r"\|\s+\|EPE-S\|\s+\|\s+([0-9.]+)\s+\|\s+([0-9.]+)", text).groups()
    assert abs(r["abs_epe_minus_s_mean"] - float(mean)) <= _digits(mean) + 1e-9
    assert abs(r["abs_epe_minus_s_std"] - float(std)) <= _digits(std) + 1e-9
    inl = re.search(r"inliers pct: ([0-9.]+)", text).group(1)
    assert abs(r["inlier_share_soft"] - float(inl)) <= _digits(inl) + 1e-9


def test_sednet_tie_rules_differ_on_these_inputs(z):
    """The golden inputs are tie-heavy: the script's order is not the exact-ties expectation, so
    the equality above is a real test of --ties numpy-argsort."""
    m = "ddcv"
    frames = ([z[f"{f}/disp"] for f in FIDS], [z[f"{f}/gt"] for f in FIDS], [z[f"{f}/sednet_negS/{m}"] for f in FIDS])
    s_auc = float(_sednet_table((GOLD / f"sednet_{m}.txt").read_text())["s"][0])
    exact = cb.evaluate(*frames, protocol=get_protocol("sednet", holes="zero"))["auc"]
    assert abs(exact - s_auc) > 0.1


@pytest.mark.parametrize("m", METHODS)
def test_poggi_preset_equals_bologna_auc_py(z, m):
    """Bologna's AUC.py (mattpoggi/self-adapting-confidence) prints 3 decimals of fractions and logs
    each image's AUC and optimum; confbench's `poggi` preset on the confidence the script read."""
    out = (GOLD / f"poggi_{m}.txt").read_text()
    bad, opt, avg = re.search(r"Avg\. bad3: ([0-9.]+)% \t& Opt\. AUC: ([0-9.]+) \t& Avg\. AUC: ([0-9.]+)", out).groups()
    log = [line.split(",") for line in (GOLD / f"poggi_{m}_log.txt").read_text().split()]
    assert len(log) == len(FIDS)
    conf = [z[f"{f}/poggi_conf/{m}"] for f in FIDS]
    p = get_protocol("poggi", holes="zero")   # the script reads holes as 0 px, like the PNGs it was given
    r = cb.evaluate([z[f"{f}/disp"] for f in FIDS], [z[f"{f}/gt"] for f in FIDS], conf, protocol=p)
    assert abs(r["auc"] - float(avg)) <= _digits(avg) + 1e-9, (r["auc"], avg)
    assert abs(r["opt_auc"] - float(opt)) <= _digits(opt) + 1e-9, (r["opt_auc"], opt)
    for f, c, (a, o) in zip(FIDS, conf, log):
        one = cb.evaluate(z[f"{f}/disp"], z[f"{f}/gt"], c, protocol=p)
        assert abs(one["auc"] - float(a)) <= _digits(a) + 1e-9 and abs(one["opt_auc"] - float(o)) <= _digits(o) + 1e-9
