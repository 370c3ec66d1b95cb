"""PSMNet: the input kind ``psmnet`` (onnxruntime), its softmax-confidence methods, and the
re-implemented network against its checkpoint (the align_corners trap, ONNX == torch) through golden
outputs of the torch model (tests/golden/psmnet_torch; no torch needed here)."""
import hashlib
import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from confbench.frame import Frame, Inputs
from confbench.inputs import psmnet as ps
from confbench.inputs.base import make_input
from confbench.methods import get_method

from conftest import SHARED_MODELS

STATS = ("peak", "entropy", "ratio", "std", "mad")
HIGHER_IS_BETTER = {"peak": True, "entropy": False, "ratio": False, "std": False, "mad": False}
CKPT = SHARED_MODELS / "psmnet-kitti2015" / "pretrained_model_KITTI2015.tar"


# ---------------------------------------------------------------- independent numpy statistics
def numpy_stats(p: np.ndarray) -> dict:
    """Statistics of p (D, H, W) (sums to 1 over axis 0), written from their definitions."""
    D = p.shape[0]
    d = np.arange(D, dtype=np.float64)[:, None, None]
    p = p.astype(np.float64)
    mean = (p * d).sum(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        plogp = np.where(p > 0, p * np.log(p), 0.0)
    out = {"disparity": mean, "peak": p.max(0), "entropy": -plogp.sum(0),
           "std": np.sqrt((p * (d - mean) ** 2).sum(0)), "mad": (p * np.abs(d - mean)).sum(0)}
    lo = np.concatenate([np.full((1,) + p.shape[1:], -1.0), p[:-1]], 0)
    hi = np.concatenate([p[1:], np.full((1,) + p.shape[1:], -1.0)], 0)
    modes = np.partition(np.where((p > lo) & (p >= hi), p, 0.0), D - 2, axis=0)  # [-2:]: the two largest
    out["ratio"] = modes[-2] / modes[-1]
    return out


def loop_ratio(curve) -> float:
    """Second / first mode of one curve by a plain loop (a plateau counts once, at its start)."""
    vals = []
    for i, v in enumerate(curve):
        left = curve[i - 1] if i > 0 else -1.0
        right = curve[i + 1] if i + 1 < len(curve) else -1.0
        if v > left and v >= right:
            vals.append(v)
    vals = sorted(vals, reverse=True) + [0.0]
    return vals[1] / vals[0]


def test_numpy_reference_on_hand_made_curves():
    bimodal = np.array([0.1, 0.5, 0.1, 0.05, 0.25, 0.0])
    plateau = np.array([0.0, 0.3, 0.3, 0.1, 0.2, 0.1])  # plateau 0.3 = one mode; second mode 0.2
    uni = np.array([0.0, 0.1, 0.8, 0.1, 0.0, 0.0])
    p = np.stack([bimodal, plateau, uni], 1)[:, :, None]
    r = numpy_stats(p)["ratio"][:, 0]
    assert r == pytest.approx([0.5, 0.2 / 0.3, 0.0])
    assert [loop_ratio(c) for c in (bimodal, plateau, uni)] == pytest.approx(list(r))
    s = numpy_stats(uni[:, None, None])
    assert s["disparity"][0, 0] == pytest.approx(2.0) and s["mad"][0, 0] == pytest.approx(0.2)
    assert s["std"][0, 0] == pytest.approx(np.sqrt(0.2))
    assert s["entropy"][0, 0] == pytest.approx(-(0.8 * np.log(0.8) + 0.2 * np.log(0.1)))


# ---------------------------------------------------------------- methods (no network)
def test_methods_read_the_aux_maps_with_the_right_direction():
    rng = np.random.default_rng(1)
    logits = rng.normal(0, 3, (192, 6, 7))
    p = np.exp(logits - logits.max(0))
    p /= p.sum(0)
    ref = numpy_stats(p)
    aux = {f"psmnet_{s}": ref[s].astype(np.float32) for s in STATS}
    inp = Inputs(disparity=ref["disparity"].astype(np.float32), aux=aux)
    for s in STATS:
        m = get_method(f"psmnet-{s}")
        assert m.needs == {"disparity", f"aux:psmnet_{s}"}
        assert m.higher_is_better is HIGHER_IS_BETTER[s]
        assert m.family == "other"
        np.testing.assert_allclose(m(inp), ref[s], rtol=1e-6, atol=1e-6)
    assert "aux:psmnet_peak" not in Inputs(disparity=inp.disparity).available()


# ---------------------------------------------------------------- shipped model
def test_shipped_onnx_and_sidecar():
    p = ps.MODEL_PATH
    assert p.is_file() and p.stat().st_size < 30e6
    side = json.loads(p.with_suffix(".json").read_text())
    assert side["sha256"] == hashlib.sha256(p.read_bytes()).hexdigest()
    assert side["weights"]["sha256"] == "1ef1b757f0ca909c6fae20281dc0283965e8d47e034e47502dcb16f845ad143d"
    assert side["outputs"][:6] == ["disparity", *STATS] and side["align_corners"] is True
    assert "/work" not in p.with_suffix(".json").read_text()
    d = make_input("psmnet").describe()
    assert d["possibly_trained_on"] == ["kitti2015"] and "fine-tuned" in d["training_note"]
    assert d["model_sha256"] == side["sha256"]


def test_padding_rule():
    assert ps.padded_size(375, 1242) == (384, 1248)
    assert ps.padded_size(100, 300) == (256, 304)
    x = ps.normalise(np.full((5, 7, 3), 255, np.uint8))
    padded, top = ps.pad_for_psmnet(x)
    assert padded.shape == (1, 3, 256, 256) and top == 251
    assert (padded[0, :, :top] == 0).all() and (padded[0, :, :, 7:] == 0).all()
    np.testing.assert_allclose(padded[0, :, top:, :7], x)


def _pair(tmp_path, h=250, w=300, shift=8, seed=0):
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.integers(0, 256, (h, w + 64, 3), dtype=np.uint8), (3, 3), 0)
    left, right = tex[:, :w], tex[:, shift:w + shift]  # right(x) = left(x + shift): disparity = shift
    lp, rp = tmp_path / "l.png", tmp_path / "r.png"
    cv2.imwrite(str(lp), left[..., ::-1])
    cv2.imwrite(str(rp), right[..., ::-1])
    return Frame(dataset="synthetic", frame_id="f0", left_path=lp, right_path=rp)


class FakeSession:
    """Stands in for onnxruntime: disparity = 1 + channel 0 of the padded left input, etc."""

    def __init__(self):
        self.calls = 0

    def run(self, names, feeds):
        self.calls += 1
        L, R = feeds["left"], feeds["right"]
        n, _, H, W = L.shape
        assert H % 16 == 0 and W % 16 == 0 and H >= 256 and W >= 256
        base = {"disparity": 10.0 + L[:, 0], "peak": L[:, 1], "entropy": R[:, 0], "ratio": R[:, 1],
                "std": L[:, 2], "mad": R[:, 2],
                "logits": np.broadcast_to(-np.arange(192, dtype=np.float32)[None, :, None, None] - L[:, :1],
                                          (n, 192, H, W))}
        return [np.ascontiguousarray(base[k], dtype=np.float32) for k in names]


def test_provide_crops_flips_and_caches(tmp_path, monkeypatch):
    fr = _pair(tmp_path)
    src = make_input("psmnet")
    fake = FakeSession()
    monkeypatch.setattr(src, "session", lambda: fake)
    L, R = ps.normalise(fr.load_left()), ps.normalise(fr.load_right())
    m = src.provide(fr, cache_dir=tmp_path / "cache", needs={"disparity", "aux:psmnet_peak"})
    assert fake.calls == 1 and m.right_disparity is None and m.cost_volume is None
    np.testing.assert_allclose(m.disparity, 10.0 + L[0])
    np.testing.assert_allclose(m.aux["psmnet_peak"], L[1])
    np.testing.assert_allclose(m.aux["psmnet_mad"], R[2])
    assert set(m.aux) == set(ps.AUX_NAMES)
    # second call: from the cache, same maps
    m2 = src.provide(fr, cache_dir=tmp_path / "cache", needs={"disparity"})
    assert fake.calls == 1
    for k in ps.AUX_NAMES:
        np.testing.assert_array_equal(m2.aux[k], m.aux[k])
    np.testing.assert_array_equal(m2.disparity, m.disparity)
    # a changed model invalidates the cache
    monkeypatch.setattr(src, "model_sha256", lambda: "0" * 64)
    src.provide(fr, cache_dir=tmp_path / "cache", needs={"disparity"})
    assert fake.calls == 2
    # the right view: network on the flipped, swapped pair, flipped back
    m3 = src.provide(fr, cache_dir=tmp_path / "cache", needs={"disparity", "right_disparity"})
    assert fake.calls == 4
    np.testing.assert_allclose(m3.right_disparity, 10.0 + R[0], rtol=1e-6)
    # cost volume = -log p, on request, not cached
    m4 = src.provide(fr, cache_dir=tmp_path / "cache", needs={"cost_volume"})
    assert fake.calls == 5 and m4.cost_volume.shape == (192,) + fr.load_left().shape[:2]
    src.provide(fr, cache_dir=tmp_path / "cache", needs={"disparity"})  # cached by the cost-volume call
    assert fake.calls == 5
    # logits -d - L0: -log p(d) = d + log(sum_k exp(-k)), the same at every pixel
    lse = np.log(np.exp(-np.arange(192.0)).sum())
    np.testing.assert_allclose(m4.cost_volume[5], 5.0 + lse, rtol=1e-5)


def test_bad_params():
    from confbench.errors import ConfigError

    with pytest.raises(ConfigError, match="with_right"):
        make_input({"type": "psmnet", "with_right": "yes"})
    with pytest.raises(ConfigError, match="not found"):
        make_input({"type": "psmnet", "model": "nope.onnx"})


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    """The shipped ONNX on a 250x300 random-texture pair with an 8 px shift (2 threads)."""
    fr = _pair(tmp_path_factory.mktemp("psm"))
    src = make_input({"type": "psmnet", "threads": 2})
    return fr, src.provide(fr, needs={"disparity", "cost_volume"} | {f"aux:{a}" for a in ps.AUX_NAMES})


def test_real_network_on_a_shifted_pair(real_run):
    fr, m = real_run
    assert m.disparity.shape == (250, 300) and m.cost_volume.shape == (192, 250, 300)
    inner = m.disparity[20:-20, 40:-20]
    assert abs(float(np.median(inner)) - 8.0) < 0.5


def test_onnx_stats_equal_numpy_from_its_own_probabilities(real_run):
    fr, m = real_run
    p = np.exp(-m.cost_volume.astype(np.float64))
    np.testing.assert_allclose(p.sum(0), 1.0, atol=1e-4)
    ref = numpy_stats(p)
    np.testing.assert_allclose(m.disparity, ref["disparity"], atol=2e-3)
    for s in STATS:
        np.testing.assert_allclose(m.aux[f"psmnet_{s}"], ref[s], atol=2e-3, rtol=1e-3, err_msg=s)
        conf = get_method(f"psmnet-{s}")(Inputs(disparity=m.disparity, aux=m.aux))
        np.testing.assert_array_equal(conf, m.aux[f"psmnet_{s}"])


# ---------------------------------------------------------------- the network itself, against torch
# tests/golden/psmnet_torch: the torch PSMNet (baselines/psmnet.py) with the authors' checkpoint on a
# generated pair (benchmarks/reference_checks/make_psmnet_golden.py; PROVENANCE.md). No torch here.
GOLD = Path(__file__).resolve().parent / "golden" / "psmnet_torch"


@pytest.fixture(scope="module")
def golden_run():
    g = np.load(GOLD / "golden.npz")
    res = ps.run_psmnet(make_input({"type": "psmnet", "threads": 2}).session(), g["left"], g["right"])
    return g, res


def test_golden_provenance_names_the_shipped_checkpoint():
    """The golden was made from the very checkpoint the bundled ONNX was exported from."""
    text = (GOLD / "PROVENANCE.md").read_text()
    side = json.loads((Path(ps.__file__).parents[1] / "models" / "psmnet.json").read_text())
    assert "pretrained_model_KITTI2015.tar" in text and "torch 2." in text
    assert re.search(r"sha256 ([0-9a-f]{64})", text).group(1) == side["weights"]["sha256"]


def test_onnx_equals_torch(golden_run):
    g, res = golden_run
    assert float(np.abs(res["disparity"] - g["torch_disparity"]).max()) <= 1e-3
    for s in STATS:
        np.testing.assert_allclose(res[s], g[f"torch_{s}"], rtol=1e-4, atol=1e-3, err_msg=s)


def test_align_corners_trap_bias(golden_run):
    """align_corners=False (the trap) shifts the torch map by more than a pixel; the ONNX is not it."""
    g, res = golden_run
    shift = float((g["wrong_disparity"] - g["torch_disparity"]).mean())
    assert 0.7 < shift < 2.5
    assert abs(float((res["disparity"] - g["torch_disparity"]).mean())) < 1e-3


def test_torch_stats_equal_numpy():
    """baselines.psmnet.distribution_stats (torch; golden) = the numpy definitions, on hand-made logits."""
    g = np.load(GOLD / "golden.npz")
    logits = g["stats_logits"]
    s = {k[len("stats_torch_"):]: g[k] for k in g.files if k.startswith("stats_torch_")}
    assert set(s) >= {"disparity", *STATS}
    p = np.exp(logits[0].astype(np.float64) - logits[0].max(0))
    p /= p.sum(0)
    ref = numpy_stats(p)
    for k in ("disparity", *STATS):
        np.testing.assert_allclose(s[k], ref[k], atol=1e-4, rtol=1e-4, err_msg=k)
    s = {k: v[None] for k, v in s.items()}
    assert s["ratio"][0, 0, 0] < 1e-20 and s["ratio"][0, 0, 1] < 1e-3
    assert loop_ratio(p[:, 0, 1]) == pytest.approx(float(s["ratio"][0, 0, 1]), rel=1e-4)
