"""Pandora (CNES) wrapper: exactly Pandora's own confidence_prediction output.

Pandora is called on its own datasets with the wrapper's guard rows put first (Pandora 1.9 reads
freed memory for the first pixels otherwise, tests/test_pandora_upstream.py), so the comparison
is of the conversion, not of which garbage two calls read. pandora is in the dev extra (.ci/run
installs it): missing in CI is a failure."""
import numpy as np
import pytest

from conftest import need_module

need_module("pandora", "the Pandora parity tests")

from confbench.frame import Inputs  # noqa: E402
from confbench.methods import get_method, method_names  # noqa: E402


def _pandora_native(tmp_path, D=6, H=12, W=24, seed=0):
    """Pandora's own census cost volume on a small pair, with a per-pixel disparity grid."""
    import cv2
    from pandora import matching_cost
    from pandora.img_tools import create_dataset_from_inputs

    rng = np.random.default_rng(seed)
    R = rng.integers(0, 256, (H, W + D)).astype(np.uint8)
    L = R[:, :W].copy()
    R = np.ascontiguousarray(R[:, 3:3 + W])
    cv2.imwrite(str(tmp_path / "l.png"), L)
    cv2.imwrite(str(tmp_path / "r.png"), R)
    il = create_dataset_from_inputs({"img": str(tmp_path / "l.png"), "disp": [-(D - 1), 0], "nodata": -9999})
    ir = create_dataset_from_inputs({"img": str(tmp_path / "r.png"), "disp": None, "nodata": -9999})
    mc = matching_cost.AbstractMatchingCost(matching_cost_method="census", window_size=5, subpix=1, band=None)
    grids = (il["disparity"].sel(band_disp="min").data, il["disparity"].sel(band_disp="max").data)
    cv = mc.compute_cost_volume(il, ir, mc.allocate_cost_volume(il, grids, None))
    data = cv["cost_volume"].data  # (row, col, disp), disp = -(D-1) .. 0
    disps = cv.coords["disp"].values
    # per-pixel grid spanning the finite costs (the wrapper's rule), full range where none is finite
    fin = np.isfinite(data)
    lo = np.where(fin.any(2), disps[fin.argmax(2)], disps[0])
    hi = np.where(fin.any(2), disps[D - 1 - fin[:, :, ::-1].argmax(2)], disps[-1])
    il["disparity"].data[0] = lo
    il["disparity"].data[1] = hi
    # the same volume in confbench's convention: [d, y, x], d = -disp, +inf undefined
    ours = np.moveaxis(data, -1, 0)[::-1].astype(np.float32)
    ours = np.where(np.isfinite(ours), ours, np.inf).astype(np.float32)
    return cv, il, ir, np.ascontiguousarray(ours)


def _guarded(cv, il):
    """Pandora's own (cv, img_left) with the wrapper's all-NaN guard rows first (full-range grid)."""
    import xarray as xr

    from confbench.methods.pandora_measures import guard_rows

    data, disps = cv["cost_volume"].data, cv.coords["disp"].values
    H, W, D = data.shape
    G = guard_rows(D, W)
    vol = np.concatenate([np.full((G, W, D), np.nan, np.float32), data.astype(np.float32)])
    grid = il["disparity"].data.astype(np.float32)
    pad = np.stack([np.full((G, W), disps[0], np.float32), np.full((G, W), disps[-1], np.float32)])
    rows, cols = np.arange(G + H), cv.coords["col"].values
    gcv = xr.Dataset({"cost_volume": (("row", "col", "disp"), vol)},
                     coords={"row": rows, "col": cols, "disp": disps}, attrs=dict(cv.attrs))
    gil = xr.Dataset({"disparity": (("band_disp", "row", "col"), np.concatenate([pad, grid], axis=1))},
                     coords={"band_disp": ["min", "max"], "row": rows, "col": cols})
    return gcv, gil, G


def test_registered():
    assert {"pandora-ambiguity", "pandora-risk-max", "pandora-risk-min"} <= set(method_names())
    assert get_method("pandora-ambiguity").family == "cost-volume"


@pytest.mark.parametrize("normalization", [True, False])
def test_ambiguity_parity(tmp_path, normalization):
    from pandora.cost_volume_confidence.ambiguity import Ambiguity

    cv, il, ir, ours = _pandora_native(tmp_path)
    gcv, gil, G = _guarded(cv, il)
    amb = Ambiguity(confidence_method="ambiguity", normalization=False)
    _, out = amb.confidence_prediction(None, gil, ir, gcv)
    want = out["confidence_measure"].sel(indicator="confidence_from_ambiguity").values[G:]
    if normalization:  # Pandora's percentile normalisation over the image's rows
        want = 1 - amb.normalize_with_percentile(1 - want)
    got = get_method("pandora-ambiguity", normalization=normalization)(
        Inputs(disparity=np.ones(ours.shape[1:], np.float32), cost_volume=ours))
    np.testing.assert_array_equal(got, want.astype(np.float32))
    assert np.isfinite(got).all() and got.std() > 0


def test_risk_parity(tmp_path):
    from pandora.cost_volume_confidence.risk import Risk

    cv, il, ir, ours = _pandora_native(tmp_path, seed=1)
    gcv, gil, G = _guarded(cv, il)
    _, out = Risk(confidence_method="risk").confidence_prediction(None, gil, ir, gcv)
    inp = Inputs(disparity=np.ones(ours.shape[1:], np.float32), cost_volume=ours)
    for which in ("max", "min"):
        want = out["confidence_measure"].sel(indicator=f"confidence_from_risk_{which}").values[G:]
        got = get_method(f"pandora-risk-{which}")(inp)
        np.testing.assert_array_equal(got, -want.astype(np.float32))


def test_ambiguity_definition_without_normalisation():
    """Re-implementation from the definition: count of disparities with normalised cost <= min + eta, summed over eta."""
    rng = np.random.default_rng(3)
    D, H, W = 7, 4, 10
    cv = rng.uniform(0, 2, (D, H, W)).astype(np.float32)
    for d in range(D):
        cv[d, :, :d] = np.inf
    got = get_method("pandora-ambiguity", normalization=False)(Inputs(disparity=np.ones((H, W), np.float32),
                                                                      cost_volume=cv))
    etas = np.arange(0.0, 0.7, 0.01)
    lo, hi = cv[np.isfinite(cv)].min(), cv[np.isfinite(cv)].max()
    for y in range(H):
        for x in range(W):
            c = [(float(v) - lo) / (hi - lo) for v in cv[:, y, x] if np.isfinite(v)]
            m = min(c)
            amb = sum(sum(1 for v in c if v <= m + e) for e in etas.astype(np.float32))
            assert got[y, x] == pytest.approx(1 - amb, abs=1e-3)
