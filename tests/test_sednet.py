"""SEDNet in confbench: the precomputed ``sednet`` method and the ``sednet-head`` ONNX head."""
import hashlib
import json
from itertools import combinations

import numpy as np
import pytest

from confbench.errors import ConfigError, FormatError, InputError, MissingInputError
from confbench.frame import Inputs
from confbench.methods import get_method
from confbench.methods import sednet as sd

import refimpl
from conftest import need_shared



# --------------------------------------------------------------------------- helpers
def _random_stack(rng, shape=(7, 9), nan_frac=0.15):
    base = rng.uniform(1, 150, shape).astype(np.float32)
    stack = np.stack([base + rng.normal(0, s, shape) for s in (0, 1, 3, 8)]).astype(np.float32)
    stack[rng.random(stack.shape) < nan_frac] = np.nan
    return stack


def _auc(err, conf):
    """Density-EPE AUC, plain numpy (tests/refimpl.py; NaN confidence = lowest)."""
    from refimpl import exact_ties_curve, trapezoid_auc

    c = np.where(np.isfinite(conf), conf, -np.inf).astype(np.float64)
    return trapezoid_auc(exact_ties_curve(err.astype(np.float64), c))


def _random_auc(err, seeds=(0, 1, 2)):
    return float(np.mean([_auc(err, np.random.default_rng(s).random(err.size)) for s in seeds]))


def _head_vs_random(stack, gt, maxdisp=192.0):
    conf = get_method("sednet-head")(Inputs(disparity=stack[0], stack=stack))
    valid = np.isfinite(gt) & (gt > 0) & (gt < maxdisp) & np.isfinite(stack[0])
    err = np.abs(stack[0] - gt)[valid]
    return _auc(err, conf[valid]), _random_auc(err), float(err.mean())


# --------------------------------------------------------------------------- features
def test_pairs_follow_sednet_loop_order():
    # SEDNet: for i in range(4): for j in range(i+1, 4) over [pred0..pred3], pred3 = final;
    # our list is [stack[3], stack[2], stack[1], stack[0]]
    order = [3, 2, 1, 0]
    assert sd.PAIRS == tuple((order[i], order[j]) for i, j in combinations(range(4), 2))
    assert sd.PAIRS == ((3, 2), (3, 1), (3, 0), (2, 1), (2, 0), (1, 0))


@pytest.mark.parametrize("policy", ["fill", "lowest"])
def test_features_match_brute_force_loop(policy):
    rng = np.random.default_rng(3)
    stack = _random_stack(rng)
    maxdisp = 192.0
    feats, invalid = sd.sednet_features(stack, maxdisp=maxdisp, nan_policy=policy)
    assert feats.dtype == np.float32 and feats.shape == (6,) + stack.shape[1:]
    H, W = stack.shape[1:]
    for y in range(H):
        for x in range(W):
            v = [float(stack[k, y, x]) for k in range(4)]
            bad = not np.isfinite(v[0]) or (policy == "lowest" and not all(np.isfinite(v)))
            assert invalid[y, x] == bad
            if bad:
                assert np.all(feats[:, y, x] == 0)
                continue
            v = [u if np.isfinite(u) else v[0] for u in v]  # fill with the full-resolution level
            lst = [v[3], v[2], v[1], v[0]]
            want = [((lst[i] / maxdisp) - (lst[j] / maxdisp)) ** 2 for i, j in combinations(range(4), 2)]
            np.testing.assert_allclose(feats[:, y, x], want, rtol=1e-5, atol=1e-12)


def test_features_reject_bad_input():
    with pytest.raises(InputError, match=r"\(4, H, W\)"):
        sd.sednet_features(np.zeros((3, 4, 4), np.float32))
    with pytest.raises(ConfigError, match="nan_policy"):
        sd.sednet_features(np.zeros((4, 4, 4), np.float32), nan_policy="zero")
    with pytest.raises(ConfigError, match="maxdisp"):
        sd.sednet_features(np.zeros((4, 4, 4), np.float32), maxdisp=0)


# --------------------------------------------------------------------------- ONNX vs torch / numpy
def test_onnx_export_equals_torch(tmp_path):
    torch = pytest.importorskip("torch", reason=(
        "unavailable runtime: torch (the [baselines] extra, several hundred MB) is not installed by .ci/run; covered by tests/golden/baselines_torch "
        "(tests/test_torch_goldens.py::test_sednet_head_onnx_from_state_equals_torch)"))
    import onnx  # noqa: F401  (the dev extra)
    from baselines.sednet_head import build_model, fold_feature_scale, onnx_from_state

    torch.manual_seed(1)
    model = build_model().eval()
    scale = 192.0  # the training-time preconditioning folded into fc1 at export
    path = tmp_path / "head.onnx"
    onnx_from_state(fold_feature_scale(model.state_dict(), scale), path)
    rng = np.random.default_rng(0)
    feats = (rng.random((6, 13, 17)) ** 4 * 0.05).astype(np.float32)
    out = sd.run_head(feats, model=path)
    with torch.no_grad():
        ref = model(torch.from_numpy(feats.reshape(6, -1).T.copy() * np.float32(scale))).numpy()
    assert out.shape == (4, 13, 17)
    np.testing.assert_allclose(out.reshape(4, -1).T, ref, rtol=1e-5, atol=1e-5)


def _numpy_head(model_path, feats):
    """Independent evaluation of the shipped graph: its weights, our own MLP in numpy."""
    import onnx  # the dev extra
    from onnx import numpy_helper

    m = onnx.load(str(model_path))
    w = {i.name: numpy_helper.to_array(i).astype(np.float64) for i in m.graph.initializer}
    assert [n.op_type for n in m.graph.node] == ["Conv", "Elu", "Conv", "Elu", "Conv"]
    x = feats.reshape(6, -1).T.astype(np.float64)
    elu = lambda z: np.where(z > 0, z, np.expm1(np.minimum(z, 0)))  # noqa: E731
    for k, name in enumerate(("fc1", "fc2", "fc3")):
        W, b = w[f"{name}_w"][:, :, 0, 0], w[f"{name}_b"]
        assert W.shape == ((12, 6), (6, 12), (4, 6))[k]
        x = x @ W.T + b
        if k < 2:
            x = elu(x)
    return x.T.reshape((4,) + feats.shape[1:])


def test_shipped_model_matches_numpy_mlp_and_sidecar():
    assert sd.DEFAULT_MODEL.is_file(), "confbench/models/sednet_head.onnx must ship with confbench"
    rng = np.random.default_rng(5)
    stack = _random_stack(rng, (11, 12), nan_frac=0.0)
    feats, _ = sd.sednet_features(stack)
    out = sd.run_head(feats)
    np.testing.assert_allclose(out, _numpy_head(sd.DEFAULT_MODEL, feats), rtol=1e-5, atol=1e-5)
    side = json.loads(sd.DEFAULT_MODEL.with_suffix(".json").read_text())
    sha = hashlib.sha256(sd.DEFAULT_MODEL.read_bytes()).hexdigest()
    assert side["sha256"] == sha
    assert not any("kitti" in f.lower() or "middeval3" in f.lower() for f in side["training_frames"])
    desc = get_method("sednet-head").describe()
    assert desc["model_sha256"] == sha and "model_sha256_mismatch" not in desc
    assert desc["family"] == "learned-onnx" and desc["needs"] == ["disparity", "stack"]


# --------------------------------------------------------------------------- method behaviour
def test_head_confidence_is_minus_last_log_sigma_and_nan_policies():
    rng = np.random.default_rng(7)
    stack = _random_stack(rng, (10, 11), nan_frac=0.0)
    stack[0, 0, 0] = np.nan          # no full-resolution disparity
    stack[2, 1, 1] = np.nan          # a coarse level missing
    inp = Inputs(disparity=stack[0], stack=stack)
    fill = get_method("sednet-head", nan_policy="fill")(inp)
    low = get_method("sednet-head", nan_policy="lowest")(inp)
    feats, _ = sd.sednet_features(stack, nan_policy="fill")
    want = -sd.run_head(feats)[3]
    assert fill.dtype == np.float32 and fill.shape == (10, 11)
    assert np.isnan(fill[0, 0]) and np.isnan(low[0, 0])
    assert np.isfinite(fill[1, 1]) and np.isnan(low[1, 1])
    ok = np.ones_like(fill, bool)
    ok[0, 0] = False
    np.testing.assert_allclose(fill[ok], want[ok], rtol=1e-6)
    ok[1, 1] = False
    np.testing.assert_array_equal(fill[ok], low[ok])


def test_missing_stack_is_a_clear_missing_input_error():
    inp = Inputs(disparity=np.ones((5, 6), np.float32), frame_id="000046_10", dataset="kitti2015",
                 input_name="igev")
    m = get_method("sednet-head")
    assert "stack" in m.needs
    with pytest.raises(MissingInputError, match=r"'sednet-head' needs 'stack'.*kitti2015/000046_10"):
        m(inp)
    with pytest.raises(MissingInputError, match=r"needs 'stack'.*with_stack=True"):
        sd.sednet_head(inp)  # the method's own check, past the runner's needs check


def test_stack_shape_mismatch_is_input_error():
    stack = np.ones((4, 5, 7), np.float32)
    with pytest.raises(InputError, match="frame's resolution"):
        get_method("sednet-head")(Inputs(disparity=np.ones((5, 6), np.float32), stack=stack))


# --------------------------------------------------------------------------- quality
def test_shipped_head_beats_random_on_generated_scenes():
    """Pooled over the three rendered scene kinds (seed 11, none of them a training frame)."""
    from confbench.datasets.sample import render_scene
    from confbench.inputs.matchers import compute_matcher

    errs, confs = [], []
    for kind in ("planes", "sphere", "boxes"):
        sc = render_scene(kind, seed=11, shape=(240, 320))
        stack = compute_matcher("sgbm", sc["left"], sc["right"], ndisp=sc["ndisp"], with_right=False,
                                with_stack=True).stack
        conf = get_method("sednet-head")(Inputs(disparity=stack[0], stack=stack))
        valid = np.isfinite(stack[0])
        errs.append(np.abs(stack[0] - sc["gt"])[valid])
        confs.append(conf[valid])
    err, conf = np.concatenate(errs), np.concatenate(confs)
    assert err.mean() > 0.2  # the scenes give SGBM real errors to rank
    ours, rnd = _auc(err, conf), _random_auc(err)
    assert ours < 0.9 * rnd, (ours, rnd)


def test_shipped_head_beats_random_on_kitti_000046():
    from confbench.inputs.matchers import compute_matcher
    from confbench.io.images import read_image
    from confbench.io.png import read_kitti_png

    k = need_shared("kitti2015", "training")
    left = read_image(k / "image_2" / "000046_10.png")
    right = read_image(k / "image_3" / "000046_10.png")
    gt = read_kitti_png(k / "disp_occ_0" / "000046_10.png")
    stack = compute_matcher("sgbm", left, right, ndisp=None, with_right=False, with_stack=True).stack
    ours, rnd, _ = _head_vs_random(stack, gt)
    assert ours < 0.95 * rnd, (ours, rnd)


# --------------------------------------------------------------------------- precomputed sednet
def _write_log_sigma(tmp_path, fid="seq/000001", shape=(6, 8), seed=0):
    rng = np.random.default_rng(seed)
    log_s = rng.normal(0.0, 1.5, shape).astype(np.float32)  # negative values are normal for log sigma
    log_s[0, 0] = 0.0
    log_s[1, 2] = np.nan
    root = tmp_path / "logs"
    (root / fid).parent.mkdir(parents=True, exist_ok=True)
    np.save(root / f"{fid}.npy", log_s)
    sroot = tmp_path / "sigma"
    (sroot / fid).parent.mkdir(parents=True, exist_ok=True)
    np.save(sroot / f"{fid}.npy", np.exp(log_s))
    return root, sroot, log_s


def test_precomputed_sednet_sigma_and_log_sigma_orientation(tmp_path):
    fid = "seq/000001"
    root, sroot, log_s = _write_log_sigma(tmp_path, fid)
    inp = Inputs(disparity=np.ones(log_s.shape, np.float32), frame_id=fid, dataset="kitti2015")
    c_log = get_method("sednet", root=str(root), kind="log_sigma")(inp)
    c_sig = get_method("sednet", root=str(sroot), kind="sigma")(inp)
    fin = np.isfinite(log_s)
    assert c_log.dtype == np.float32
    np.testing.assert_array_equal(c_log[fin], -log_s[fin])             # 0 and negatives kept
    np.testing.assert_allclose(c_sig[fin], -np.exp(log_s[fin]), rtol=1e-6)
    assert np.isnan(c_log[1, 2]) and np.isnan(c_sig[1, 2])
    # same ranking; larger uncertainty -> lower confidence
    assert np.array_equal(np.argsort(c_log[fin], kind="stable"), np.argsort(c_sig[fin], kind="stable"))
    i, j = np.unravel_index(np.nanargmax(log_s), log_s.shape)
    assert c_log[i, j] == np.nanmin(c_log)
    m = get_method("sednet", root=str(root), kind="log_sigma")
    assert m.family == "precomputed" and m.higher_is_better and m.needs == {"disparity"}


def test_precomputed_sednet_errors(tmp_path):
    fid = "seq/000001"
    root, _, log_s = _write_log_sigma(tmp_path, fid)
    inp = Inputs(disparity=np.ones(log_s.shape, np.float32), frame_id=fid, dataset="kitti2015")
    with pytest.raises(ConfigError, match="kind"):
        get_method("sednet", root=str(root))(inp)
    with pytest.raises(ConfigError, match="root"):
        get_method("sednet", kind="sigma")(inp)
    # log sigma declared as sigma: negative values are detected
    with pytest.raises(FormatError, match="log_sigma"):
        get_method("sednet", root=str(root), kind="sigma")(inp)
    with pytest.raises(InputError, match=r"shape \(6, 8\), expected \(6, 9\)"):
        get_method("sednet", root=str(root), kind="log_sigma")(
            Inputs(disparity=np.ones((6, 9), np.float32), frame_id=fid, dataset="kitti2015"))
    with pytest.raises(InputError, match="000002"):
        get_method("sednet", root=str(root), kind="log_sigma")(
            Inputs(disparity=np.ones(log_s.shape, np.float32), frame_id="seq/000002"))


def test_precomputed_sednet_pfm_keeps_negative_values(tmp_path):
    from confbench.io.pfm import write_pfm

    log_s = np.array([[-2.0, 0.0, 1.5], [-0.5, 3.0, -4.0]], np.float32)
    write_pfm(tmp_path / "a.pfm", log_s)
    inp = Inputs(disparity=np.ones(log_s.shape, np.float32), frame_id="a")
    conf = get_method("sednet", root=str(tmp_path), kind="log_sigma", fmt="pfm")(inp)
    np.testing.assert_array_equal(conf, -log_s)


def test_pth_converter_unbatches_and_removes_kitti_padding(tmp_path):
    torch = pytest.importorskip("torch", reason=(
        "unavailable runtime: torch (the [baselines] extra, several hundred MB) is not installed by .ci/run; the conversion is covered "
        "without torch by tests/test_torch_goldens.py::test_pth_converter_unbatches_and_removes_kitti_padding "
        "(the loaded dict as arrays); only torch.load of the .pth is left here"))

    from baselines.sednet_pth_to_npy import convert

    rng = np.random.default_rng(0)
    h, w, H, W = 5, 7, 8, 10            # KITTI pads at the top and on the right
    maps = rng.normal(size=(3, H, W)).astype(np.float32)
    torch.save({"disp_est": [torch.from_numpy(maps[:2] + 10), torch.from_numpy(maps[2:] + 10)],
                "uncert_est": [torch.from_numpy(maps[:2]), torch.from_numpy(maps[2:])]}, tmp_path / "t.pth")
    from helpers.kitti_list import write_kitti_list

    write_kitti_list(tmp_path, 3, h, w)
    n = convert(tmp_path / "t.pth", tmp_path / "list.txt", tmp_path / "unc", tmp_path / "data", tmp_path / "disp")
    assert n == 3
    for i in range(3):
        u = np.load(tmp_path / "unc" / f"00000{i}_10.npy")
        np.testing.assert_array_equal(u, maps[i, H - h:, :w])
        np.testing.assert_array_equal(np.load(tmp_path / "disp" / f"00000{i}_10.npy"), maps[i, H - h:, :w] + 10)
    inp = Inputs(disparity=np.ones((h, w), np.float32), frame_id="000001_10", dataset="kitti2015")
    conf = get_method("sednet", root=str(tmp_path / "unc"), kind="log_sigma")(inp)
    np.testing.assert_array_equal(conf, -maps[1, H - h:, :w])


def test_sednet_loss_matches_numpy_brute_force():
    torch = pytest.importorskip("torch", reason=(
        "unavailable runtime: torch (the [baselines] extra, several hundred MB) is not installed by .ci/run; covered by tests/golden/baselines_torch "
        "(tests/test_torch_goldens.py::test_sednet_loss_numpy_brute_force_equals_torch)"))
    from baselines.sednet_head import SCALE_WEIGHTS, sednet_loss

    rng = np.random.default_rng(4)
    n = 300
    gt = rng.uniform(1, 100, n)
    disps = gt[:, None] + rng.standard_t(2, (n, 4)) * np.array([3.0, 2.0, 1.0, 0.5])
    log_s = rng.normal(0, 1, (n, 4))
    loss, _ = sednet_loss(torch.tensor(log_s), torch.tensor(disps), torch.tensor(gt))

    total = refimpl.sednet_loss_brute_force(log_s, disps, gt, SCALE_WEIGHTS)
    assert float(loss) == pytest.approx(total, rel=1e-6)
