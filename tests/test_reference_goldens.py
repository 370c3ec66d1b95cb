"""The `laf` and `sednet` presets equal the field's own scripts, run for real (issue #22).

tests/golden/reference_scripts/ holds the output files of LAF-Net's ``evaluate.py`` and SEDNet's
``generate_statistic.py`` (github.com/lly00412/SEDNet; the scripts are never committed), run
unmodified on the small inputs stored beside them (``inputs.npz``), and PROVENANCE.md (commit,
command, versions); benchmarks/reference_checks/make_goldens.py regenerates them (needs torch).
Here confbench evaluates the same inputs through ``confbench.evaluate`` (the run's path) and must
equal the scripts' own values: at full precision where the script keeps them (its globals, captured
after it ran, ``*_values.json``), else to the digits it prints. Every preset is used as shipped (no
other protocol setting).
"""
import json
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
    assert sorted(p.name for p in GOLD.glob("*_values.json")) == sorted(
        [f"laf_{m}_values.json" for m in METHODS] + [f"poggi_{m}_values.json" for m in METHODS])
    assert "github.com/mattpoggi/self-adapting-confidence" in text


def _digits(s: str) -> float:
    """Half a unit of the last printed digit."""
    return 0.5 * 10.0 ** -len(s.split(".")[1]) if "." in s else 0.5


def _values(name: str) -> dict:
    """The script's own figures at full precision (its globals after it ran, capture.py)."""
    return json.loads((GOLD / f"{name}_values.json").read_text())


@pytest.mark.parametrize("m", METHODS)
def test_laf_preset_as_shipped_equals_evaluate_py(z, m):
    """``protocol="laf"`` with no other setting: the script's Avg. AUC, Opt. AUC, Avg. bad3 and each
    image's AUC to 1e-6 AUC points (x100), and its printed lines to their digits."""
    v = _values(f"laf_{m}")
    out = (GOLD / f"laf_{m}.txt").read_text()
    assert float(re.search(r"^Avg\. AUC: ([0-9.]+)$", out, re.M).group(1)) == pytest.approx(100 * v["avg_AUC"], abs=5e-7)
    conf = lambda f: z[f"{f}/conf/{m}"]  # noqa: E731
    r = cb.evaluate([z[f"{f}/disp"] for f in FIDS], [z[f"{f}/gt"] for f in FIDS], [conf(f) for f in FIDS],
                    protocol="laf")
    assert abs(r["auc"] - 100 * v["avg_AUC"]) <= 1e-6, (r["auc"], v["avg_AUC"])
    assert abs(r["opt_auc"] - 100 * v["opt_AUC"]) <= 1e-6, (r["opt_auc"], v["opt_AUC"])
    assert abs(r["mean"] - v["avg_b3"]) <= 1e-12, (r["mean"], v["avg_b3"])
    assert len(v["AUCs"]) == len(FIDS)
    for f, a, o in zip(FIDS, v["AUCs"], v["opts"]):   # and every image on its own
        one = cb.evaluate(z[f"{f}/disp"], z[f"{f}/gt"], conf(f), protocol="laf")
        assert abs(one["auc"] - 100 * a) <= 1e-6 and abs(one["opt_auc"] - 100 * o) <= 1e-6, (f, one["auc"], a)


def _sednet_table(text):
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.split("|")[1:-1]]
        if len(cells) >= 3:
            rows.setdefault(cells[0], cells[1:])
    return rows


@pytest.mark.skipif(int(np.__version__.split(".")[0]) < 2, reason=(
    "host lacks NumPy 2: the golden was made with NumPy 2, and SEDNet's script (and so the preset) orders "
    "tied confidences by the installed NumPy's argsort"))
@pytest.mark.parametrize("m", METHODS)
def test_sednet_preset_as_shipped_equals_generate_statistic_py(z, m):
    """``protocol="sednet"`` with no other setting: the script's AUC(EPE), AUC(D1) and optimum (it
    prints 15-17 significant digits) to 1e-5 AUC points; its Pearson coefficient and |EPE-S| figures
    (``uncertainty_stats``, which adds statistics and changes no AUC) to its printed digits."""
    text = (GOLD / f"sednet_{m}.txt").read_text()
    rows = _sednet_table(text)
    s_auc, s_d1, s_r = rows["s"][:3]
    opt_auc = rows["gt_error"][0]
    frames = ([z[f"{f}/disp"] for f in FIDS], [z[f"{f}/gt"] for f in FIDS], [z[f"{f}/sednet_negS/{m}"] for f in FIDS])
    r = cb.evaluate(*frames, protocol="sednet")
    # the script averages in float32: its AUC agrees to ~1e-5 AUC points, not to its 15 printed digits
    assert abs(r["auc"] - float(s_auc)) <= 1e-5, (r["auc"], s_auc)
    assert abs(r["opt_auc"] - float(opt_auc)) <= 1e-5, (r["opt_auc"], opt_auc)
    assert abs(r["auc_d1"] - float(s_d1)) <= 1e-5, (r["auc_d1"], s_d1)
    st = cb.evaluate(*frames, protocol=get_protocol("sednet", uncertainty_stats=True))
    assert st["auc"] == r["auc"]
    assert abs(st["pearson"] - float(s_r)) <= _digits(s_r) + 1e-9
    mean, std = re.search(r"\|\s+\|EPE-S\|\s+\|\s+([0-9.]+)\s+\|\s+([0-9.]+)", text).groups()
    assert abs(st["abs_epe_minus_s_mean"] - float(mean)) <= _digits(mean) + 1e-9
    assert abs(st["abs_epe_minus_s_std"] - float(std)) <= _digits(std) + 1e-9
    inl = re.search(r"inliers pct: ([0-9.]+)", text).group(1)
    assert abs(st["inlier_share_soft"] - float(inl)) <= _digits(inl) + 1e-9


def test_sednet_tie_rules_differ_on_these_inputs(z):
    """The golden inputs are tie-heavy: the script's order is not the exact-ties expectation, so
    the equality above is a real test of --ties numpy-argsort."""
    m = "ddcv"
    frames = ([z[f"{f}/disp"] for f in FIDS], [z[f"{f}/gt"] for f in FIDS], [z[f"{f}/sednet_negS/{m}"] for f in FIDS])
    s_auc = float(_sednet_table((GOLD / f"sednet_{m}.txt").read_text())["s"][0])
    exact = cb.evaluate(*frames, protocol=get_protocol("sednet", ties="exact"))["auc"]
    assert abs(exact - s_auc) > 0.1


@pytest.mark.parametrize("m", METHODS)
def test_poggi_preset_as_shipped_equals_bologna_auc_py(z, m):
    """Bologna's AUC.py (mattpoggi/self-adapting-confidence) prints 3 decimals; its own float64
    avg_AUC, opt_AUC, avg_badt ("Avg. bad3") and per-image lists were kept by capture.py. confbench's
    ``protocol="poggi"`` with no other setting, on the confidence the script read, equals them to 1e-9."""
    v = _values(f"poggi_{m}")
    out = (GOLD / f"poggi_{m}.txt").read_text()
    bad, opt, avg = re.search(r"Avg\. bad3: ([0-9.]+)% \t& Opt\. AUC: ([0-9.]+) \t& Avg\. AUC: ([0-9.]+)", out).groups()
    assert (f"{100 * v['avg_badt']:2.3f}", f"{v['opt_AUC']:.3f}", f"{v['avg_AUC']:.3f}") == (bad, opt, avg)
    conf = [z[f"{f}/poggi_conf/{m}"] for f in FIDS]
    r = cb.evaluate([z[f"{f}/disp"] for f in FIDS], [z[f"{f}/gt"] for f in FIDS], conf, protocol="poggi")
    assert abs(r["auc"] - v["avg_AUC"]) <= 1e-9, (r["auc"], v["avg_AUC"])
    assert abs(r["opt_auc"] - v["opt_AUC"]) <= 1e-9, (r["opt_auc"], v["opt_AUC"])
    assert abs(r["mean"] - v["avg_badt"]) <= 1e-9, (r["mean"], v["avg_badt"])
    assert len(v["AUCs"]) == len(FIDS)
    for f, c, a, o, b in zip(FIDS, conf, v["AUCs"], v["opts"], v["badts"]):
        one = cb.evaluate(z[f"{f}/disp"], z[f"{f}/gt"], c, protocol="poggi")
        assert abs(one["auc"] - a) <= 1e-9 and abs(one["opt_auc"] - o) <= 1e-9 and abs(one["mean"] - b) <= 1e-9


def test_the_exact_tie_forms_are_one_flag_away(z):
    """`default` keeps exact ties and confbench's hole rule; the presets take them with one setting."""
    assert get_protocol("default").ties == "exact" and get_protocol("default").holes == "intersect"
    assert get_protocol("sednet").ties == "numpy-argsort" and get_protocol("sednet", ties="exact").ties == "exact"
    assert get_protocol("poggi").holes == get_protocol("laf").holes == get_protocol("sednet").holes == "zero"
