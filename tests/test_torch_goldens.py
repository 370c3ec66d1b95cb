"""What the torch-only tests check, in CI without torch: against golden outputs of the torch
baselines (tests/golden/baselines_torch, made by benchmarks/reference_checks/make_torch_goldens.py;
PROVENANCE.md there). Each test names the torch-only test whose claim it carries."""
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest

import refimpl

ROOT = Path(__file__).resolve().parents[1]
GOLD = ROOT / "tests" / "golden" / "baselines_torch" / "golden.npz"
MODELS = ROOT / "confbench" / "models"


@pytest.fixture(scope="module")
def gold():
    with np.load(GOLD) as z:
        return {k: z[k] for k in z.files}


def _session(path):
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


@pytest.mark.parametrize("name", ["ccnn", "lgc", "otb"])
def test_shipped_onnx_equals_torch_model(gold, name):
    """test_baselines_torch.py::test_onnx_export_equals_torch and ::test_shapes: the shipped ONNX
    gives the torch model's output (same weights) at a size other than the export example, in the
    torch model's output shape (CCNN: valid 9x9 convolutions, H-8 x W-8)."""
    feed = {"disparity": gold["disparity"]}
    if name == "lgc":
        feed["left_image"] = gold["left_image"].astype(np.float32)
    got = _session(MODELS / f"{name}.onnx").run(None, feed)[0]
    want = gold[f"torch_{name}"]
    h, w = gold["disparity"].shape[2:]
    assert want.shape == ((1, 1, h - 8, w - 8) if name == "ccnn" else (1, 1, h, w))
    assert got.shape == want.shape and np.ptp(want) > 0.01
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)


def test_shipped_ccnn_is_fully_convolutional():
    """test_baselines_torch.py::test_ccnn_fully_convolutional_equals_patchwise, on the shipped graph:
    the full-frame output at (y, x) is the output of the 9x9 patch there."""
    s = _session(MODELS / "ccnn.onnx")
    d = (np.random.default_rng(1).random((1, 1, 20, 23)) * 60).astype(np.float32)
    full = s.run(None, {"disparity": d})[0][0, 0]
    assert full.shape == (12, 15)
    for y, x in [(0, 0), (5, 7), (11, 14)]:
        patch = s.run(None, {"disparity": np.ascontiguousarray(d[:, :, y:y + 9, x:x + 9])})[0]
        assert patch.shape == (1, 1, 1, 1)
        np.testing.assert_allclose(patch[0, 0, 0, 0], full[y, x], atol=1e-6)


def test_sednet_head_onnx_from_state_equals_torch(gold, tmp_path):
    """test_sednet.py::test_onnx_export_equals_torch: the ONNX written by onnx_from_state from the
    torch head's state dict, with the feature scale folded into fc1, gives the torch forward on
    scaled features."""
    from baselines.sednet_head import fold_feature_scale, onnx_from_state
    from confbench.methods import sednet as sd

    state = {k[len("sednet_state_"):]: v for k, v in gold.items() if k.startswith("sednet_state_")}
    assert sorted(state) == ["fc1.bias", "fc1.weight", "fc2.bias", "fc2.weight", "fc3.bias", "fc3.weight"]
    path = tmp_path / "head.onnx"
    onnx_from_state(fold_feature_scale(state, float(gold["sednet_scale"])), path)
    feats = gold["sednet_feats"]
    out = sd.run_head(feats, model=path)
    assert out.shape == (4,) + feats.shape[1:]
    np.testing.assert_allclose(out.reshape(4, -1).T, gold["sednet_torch_log_sigma"], rtol=1e-5, atol=1e-5)


def test_sednet_loss_numpy_brute_force_equals_torch(gold):
    """test_sednet.py::test_sednet_loss_matches_numpy_brute_force: the torch sednet_loss value on
    the golden inputs is the paper's loss computed one pixel at a time."""
    from baselines.sednet_head import SCALE_WEIGHTS

    total = refimpl.sednet_loss_brute_force(gold["loss_log_sigma"], gold["loss_disps"], gold["loss_gt"], SCALE_WEIGHTS)
    assert float(gold["loss_torch"]) == pytest.approx(total, rel=1e-6)


def test_pth_converter_unbatches_and_removes_kitti_padding(tmp_path):
    """test_sednet.py::test_pth_converter_unbatches_and_removes_kitti_padding without the torch
    file: the dict torch.load returns (lists of (B, H, W) maps) is unbatched in test-list order and
    cropped by each left image's size (rows from the top, columns from the right)."""

    from confbench.models.sednet_outputs import convert_saved

    rng = np.random.default_rng(0)
    h, w, H, W = 5, 7, 8, 10
    maps = rng.normal(size=(3, H, W)).astype(np.float32)
    saved = {"disp_est": [maps[:2] + 10, maps[2:] + 10], "uncert_est": [maps[:2], maps[2:]]}
    from helpers.kitti_list import write_kitti_list

    write_kitti_list(tmp_path, 3, h, w)
    n = convert_saved(saved, tmp_path / "t.pth", tmp_path / "list.txt", tmp_path / "unc", tmp_path / "data",
                      tmp_path / "disp")
    assert n == 3
    for i in range(3):
        np.testing.assert_array_equal(np.load(tmp_path / "unc" / f"00000{i}_10.npy"), maps[i, H - h:, :w])
        np.testing.assert_array_equal(np.load(tmp_path / "disp" / f"00000{i}_10.npy"), maps[i, H - h:, :w] + 10)


@pytest.mark.parametrize("mode", ["native", "pad", "resize"])
def test_stereo_matching_export_through_confbench_predict(mode):
    """test_zoo_stereo_matching.py::test_library_export_through_confbench_predict: an ONNX written
    by the stereo_matching library's own export_onnx (inputs left_values/right_values, output
    B x H x W, fixed 32 x 64), run by confbench's StereoNet with preset="generic",
    normalize="imagenet", gives the torch forward on the library's documented input with the
    documented geometry (tests/golden/zoo_stereo_matching; the network is a small stand-in)."""
    from confbench.inputs.onnx_stereo import StereoNet

    gold = ROOT / "tests" / "golden" / "zoo_stereo_matching"
    with np.load(gold / "golden.npz") as z:
        left, right, want = z[f"{mode}_left"], z[f"{mode}_right"], z[f"{mode}_torch"]
    net = StereoNet(gold / "standin.onnx", "generic", normalize="imagenet")
    h, w = left.shape[:2]
    assert net.plan(h, w)["mode"] == mode
    got = net.predict(left, right)
    assert got.shape == (h, w) and got.dtype == np.float32
    assert np.ptp(want) > 0.1  # the stand-in's output varies over the frame
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-4 * max(1.0, float(np.abs(want).max())))
