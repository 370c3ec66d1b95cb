"""The documented Python API: `import confbench as cb` (README example) gives the CLI's numbers."""
import subprocess
import sys

import numpy as np
import pytest

import confbench as cb
from confbench.io.pfm import write_pfm

from refimpl import np_trapezoid
from synth import make_folder_dataset


def test_evaluate_equals_a_brute_force_curve():
    rng = np.random.default_rng(0)
    gt = rng.uniform(5, 50, (30, 40)).astype(np.float32)
    disp = (gt + rng.normal(0, 2, gt.shape)).astype(np.float32)
    disp[:3] = np.nan
    conf = rng.random(gt.shape).astype(np.float32)
    r = cb.evaluate(disp, gt, conf)
    # brute force: sort valid pixels by descending confidence (no ties), floor(density N) prefixes
    v = np.isfinite(disp)
    e, c = np.abs(disp[v] - gt[v]).astype(np.float64), conf[v]
    order = np.argsort(-c, kind="stable")
    n = e.size
    curve = [0.0] + [e[order[: int(np.floor(k / 20 * n))]].mean() for k in range(1, 21)]
    assert np.allclose(r["curve"], curve, rtol=1e-6)
    assert np.isclose(r["auc"], 100 * np_trapezoid(curve, dx=1 / 20), rtol=1e-6)
    # uncertainty: the negated map gives the same numbers
    assert np.isclose(cb.evaluate(disp, gt, -conf, higher_is_better=False)["auc"], r["auc"])
    # two frames pooled = one frame holding both
    two = cb.evaluate([disp, disp], [gt, gt], [conf, conf])
    assert np.isclose(two["auc"], r["auc"], rtol=1e-9)


def test_api_matches_the_cli_run(tmp_path):
    ds = make_folder_dataset(tmp_path / "ds", n=2)
    cfg = cb.load_config  # noqa: F841  (exported)
    m = cb.methods.get("da", radius=3)
    assert m.params["radius"] == 3 and "da" in cb.methods.names() and cb.datasets.get("kitti").name == "kitti"
    preds = tmp_path / "p"
    preds.mkdir()
    gts, ds_ = [], []
    for fid in ("f000", "f001"):
        g = cb.read_disparity(ds / "gt" / f"{fid}.pfm")
        d = np.where(np.isfinite(g), g + 1.5 * np.sin(np.arange(g.size).reshape(g.shape)), np.nan).astype(np.float32)
        write_pfm(preds / f"{fid}.pfm", d)
        gts.append(g), ds_.append(d)
    from confbench.cli import main

    assert main(["run", "--dataset", "folder", "--root", str(ds), "--pred", f"net={preds}", "--methods", "da",
                 "--param", "da.radius=3", "--reldepth", "none", "--no-plots", "--quiet",
                 "--out", str(tmp_path / "run")]) == 0
    _, _, sm, _ = cb.read_results(tmp_path / "run")
    from confbench.frame import Inputs

    confs = [m(Inputs(disparity=d)) for d in ds_]
    got = cb.evaluate(ds_, gts, confs)["auc"]
    assert np.isclose(got, sm.set_index("method").loc["da", "auc"], rtol=1e-9)


def test_python_dash_m_confbench():
    r = subprocess.run([sys.executable, "-m", "confbench", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("confbench ")


def test_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError):
        cb.no_such_thing  # noqa: B018


def test_a_method_called_on_a_disparity_map_and_the_message_when_it_needs_more():
    import confbench as cb
    from confbench.errors import MissingInputError

    d = (np.random.default_rng(0).random((20, 30)) * 10).astype(np.float32)
    assert cb.methods.get("da")(d).shape == d.shape
    with pytest.raises(MissingInputError, match=r"needs 'reldepth': not in the Inputs given .*"
                                                r"confbench\.Inputs\(disparity=\.\.\., reldepth=\.\.\.\)"):
        cb.methods.get("ddcv")(d)
    assert cb.methods.get("ddcv")(cb.Inputs(disparity=d, reldepth=d.copy())).shape == d.shape


def test_evaluate_says_its_unit_and_protocol():
    import confbench as cb

    rng = np.random.default_rng(1)
    gt = np.full((30, 40), 10.0, np.float32)
    d = gt + rng.normal(0, 2, gt.shape).astype(np.float32)
    r = cb.evaluate(d, gt, -np.abs(d - gt))
    p = cb.evaluate(d, gt, -np.abs(d - gt), protocol="poggi")
    assert r["auc"] == r.auc and r.unit == "density-EPE AUC x100 (px x100)" and r.protocol_name == "default"
    assert p.unit == "density-bad-3 AUC (fraction of pixels)" and p.protocol_name == "poggi"
    assert "density-EPE AUC x100" in repr(r) and "protocol='poggi'" in repr(p)
