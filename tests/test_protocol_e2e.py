"""`confbench run` end to end under the script presets, against independent computations from
the raw maps (the bundled sample dataset; the shared KITTI frames when present)."""
import numpy as np
import pandas as pd
import pytest

from confbench.cli import main
from confbench.datasets import get_dataset
from confbench.frame import Inputs
from confbench.inputs.base import make_input
from confbench.methods import get_method

from conftest import SHARED_DATA
from test_protocol_presets import laf_reference, sednet_argsort_reference

METHODS = ["da", "med", "dlb"]     # dlb / med take few distinct values: tie-heavy


def _raw(dataset, root=None, split=None, limit=None, only=None):
    """(frame_id, gt, disp, {method: oriented conf}) computed here, not read from the run."""
    frames = sorted(get_dataset(dataset).frames(root, split), key=lambda f: f.frame_id)[:limit]
    if only:
        frames = [f for f in frames if f.frame_id in only]
    src = make_input({"name": "sgbm"})
    out = []
    for f in frames:
        gt = f.load_gt()
        d = src.provide(f, None).disparity
        confs = {}
        for n in METHODS:
            m = get_method(n)
            c = np.asarray(m(Inputs(disparity=d, frame_id=f.frame_id, ndisp=f.ndisp)), np.float32)
            confs[n] = c if m.higher_is_better else -c
        out.append((f.frame_id, gt, d, confs))
    return out


def _run(tmp_path, name, *args):
    out = tmp_path / name
    rc = main(["run", "--inputs", "sgbm", "--methods", ",".join(METHODS), "--reldepth", "none",
               "--out", str(out), "--quiet", "--no-plots", *args])
    assert rc == 0
    return out, pd.read_csv(out / "summary.csv")


def _low(c):
    """Non-finite confidence -> a finite value below every finite one (the rule, written here)."""
    c = c.astype(np.float32).copy()
    fin = np.isfinite(c)
    c[~fin] = (c[fin].min() - 1000) if fin.any() else 0
    return c


def _stored_rows(out, method):
    """Per-frame result rows at full precision (task records; the CSVs keep 10 digits)."""
    from confbench.results import iter_tasks

    rows = {}
    for t, fr, recs in iter_tasks(out):
        rec = recs.get(method)
        if rec and rec.status == "ok":
            rows[t["frame"]] = rec.row
    return [rows[k] for k in sorted(rows)]


def _check_laf(tmp_path, raw, *args):
    out, sm = _run(tmp_path, "laf", "--protocol", "laf", *args)
    for n in METHODS:
        ref_auc, ref_opt = laf_reference([(gt, d, _low(c[n])) for _, gt, d, c in raw])
        rows = _stored_rows(out, n)
        assert len(rows) == len(raw)
        assert np.mean([r["auc"] for r in rows]) == pytest.approx(ref_auc, abs=1e-9), n
        assert np.mean([r["opt_auc"] for r in rows]) == pytest.approx(ref_opt, abs=1e-9), n
        for r, (_, gt, d, c) in zip(rows, raw):          # and every frame on its own
            assert r["auc"] == pytest.approx(laf_reference([(gt, d, _low(c[n]))])[0], abs=1e-9), n
        row = sm[sm.method == n].iloc[0]
        assert row.auc == pytest.approx(ref_auc, rel=1e-9), n   # summary.csv: 10 significant digits


def _check_sednet_argsort(tmp_path, raw, *args):
    from confbench.results import iter_pixels
    from refimpl import exact_ties_curve, trapezoid_auc

    out, sm = _run(tmp_path, "sed", "--protocol", "sednet", "--ties", "numpy-argsort", "--holes", "zero", *args)
    differs = 0
    for n in METHODS:
        frames = [(gt, np.where(np.isfinite(d), d, 0).astype(np.float32),
                   np.where(np.isfinite(c[n]), c[n], -np.inf).astype(np.float32)) for _, gt, d, c in raw]
        ref = sednet_argsort_reference(frames)
        assert sm[sm.method == n].iloc[0].auc == pytest.approx(ref, abs=1e-6), n
        px = list(iter_pixels(out, sm.dataset.iloc[0], "sgbm", n))     # exact ties, same pixels
        e = np.concatenate([p[1] for p in px]).astype(np.float64)
        c = np.concatenate([p[2] for p in px]).astype(np.float64)
        differs += abs(100 * trapezoid_auc(exact_ties_curve(e, c)) - ref) > 1e-3
    assert differs >= 1     # on tie-heavy measures the order matters: exact ties != the script's order


def test_laf_run_equals_independent_reimplementation(tmp_path):
    raw = _raw("sample", limit=3)
    _check_laf(tmp_path, raw, "--dataset", "sample", "--limit", "3")


def test_sednet_numpy_argsort_run_equals_the_scripts_order(tmp_path):
    # two small procedural frames (the pure-Python reference sorts every pixel): the real script's
    # own output is checked in test_reference_goldens.py
    raw = _raw("sample", only=("boxes", "planes"))
    assert len(raw) == 2
    _check_sednet_argsort(tmp_path, raw, "--dataset", "sample", "--frames", "boxes,planes")


def test_several_criteria_become_columns_and_tables(tmp_path):
    out, sm = _run(tmp_path, "multi", "--dataset", "sample", "--limit", "2", "--metric", "epe,bad3,d1")
    for col in ("auc", "auc_bad3", "opt_auc_bad3", "auc_d1", "opt_auc_d1"):
        assert col in sm.columns and sm[col].notna().all(), col
    assert (out / "tables" / "table2_bad3.md").exists() and (out / "tables" / "table2_d1.md").exists()
    assert "D1 AUC" in (out / "tables" / "table2_d1.md").read_text()


@pytest.mark.skipif(not (SHARED_DATA / "kitti2015").is_dir(), reason=f"shared data not available: {SHARED_DATA}")
def test_shared_kitti_laf_and_sednet(tmp_path):
    root = str(SHARED_DATA / "kitti2015")
    raw = _raw("kitti2015", root, "training")
    _check_laf(tmp_path, raw, "--dataset", "kitti2015", "--root", root, "--split", "training")
    _check_sednet_argsort(tmp_path, raw, "--dataset", "kitti2015", "--root", root, "--split", "training")
