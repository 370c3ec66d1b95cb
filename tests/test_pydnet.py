"""PyDNet++ (TFLite) as a real relative-depth prior: orientation checked against GT on shared frames.

Skips when ../shared/models/pydnet++ or the ``ai-edge-litert`` extra is absent.
"""
import numpy as np
import pytest
from scipy.stats import spearmanr

from conftest import SHARED_MODELS, need_module, need_shared
from confbench.frame import Frame

MODEL = SHARED_MODELS / "pydnet++" / "optimized_pydnet++.tflite"


@pytest.fixture(scope="module")
def provider():
    need_module("ai_edge_litert.interpreter", "the [tflite] extra, in the dev extra")
    if not MODEL.is_file():
        pytest.skip(f"shared model not available: {MODEL}")
    from confbench.reldepth import make_reldepth

    return make_reldepth({"type": "tflite", "model": str(MODEL), "threads": 2})


def _rho(provider, left, gt, fid):
    r = provider.provide(Frame("shared", fid, None, None), left, gt)
    assert r.shape == gt.shape and r.dtype == np.float32 and np.isfinite(r).all()
    v = np.isfinite(gt)
    return spearmanr(r[v], gt[v])[0]


def test_pydnet_kitti_orientation(provider):
    from confbench.io import read_image, read_kitti_png

    root = need_shared("kitti2015", "training")
    left = read_image(root / "image_2" / "000046_10.png")
    gt = read_kitti_png(root / "disp_occ_0" / "000046_10.png")
    raw = provider.run_network(left)
    assert raw.shape == (448, 640)
    rho = _rho(provider, left, gt, "000046_10")
    print(f"PyDNet++ Spearman with GT disparity, KITTI 000046: {rho:+.3f}")
    assert rho > 0.6  # the shared README measured -0.71 before negation


def test_pydnet_middlebury_orientation(provider):
    from confbench.io import read_image, read_pfm

    root = need_shared("middlebury", "MiddEval3", "trainingQ", "Motorcycle")
    left = read_image(root / "im0.png")
    gt = read_pfm(root / "disp0GT.pfm")
    gt = np.where(np.isfinite(gt) & (gt > 0), gt, np.nan).astype(np.float32)
    rho = _rho(provider, left, gt, "Motorcycle")
    print(f"PyDNet++ Spearman with GT disparity, MiddEval3 Motorcycle Q: {rho:+.3f}")
    assert rho > 0.65  # README: -0.78 before negation


def test_pydnet_via_registry_name(provider, monkeypatch, tmp_path):
    from confbench.reldepth import best_offline_provider, make_reldepth

    monkeypatch.setenv("CONFBENCH_MODELS", str(SHARED_MODELS))
    monkeypatch.delenv("CONFBENCH_RELDEPTH_MODEL", raising=False)
    spec = best_offline_provider()
    assert spec["type"] == "tflite" and spec["model"] == "pydnet++"
    p = make_reldepth(spec)
    d = p.describe()
    assert d["sha256_matches_registry"] is True and d["params"]["orientation"] == "farther"
    left = np.random.default_rng(0).integers(0, 255, (60, 80, 3), dtype=np.uint8)
    r1 = p.provide(Frame("toy", "x", None, None), left, cache_dir=tmp_path)
    assert r1.shape == (60, 80)
    assert np.array_equal(np.load(p.cache_path(tmp_path, Frame("toy", "x", None, None))), r1)
