"""PyTorch baselines (baselines/): shapes, ONNX export equality, resumable training. Torch only: CI
checks the shipped ONNX models against the torch outputs in tests/golden/baselines_torch
(tests/test_torch_goldens.py); the numpy label/cue helpers are in tests/test_baselines_data.py."""
import numpy as np
import pytest

torch = pytest.importorskip("torch", reason=(
    "unavailable runtime: torch (the [baselines] extra, several hundred MB) is not installed by .ci/run; shapes and ONNX = torch are covered by tests/golden/baselines_torch "
    "(tests/test_torch_goldens.py); test_training_resumes runs the torch training itself (no golden)"))
pytest.importorskip("onnx")

from baselines import data as D  # noqa: E402  (TRAIN_FRAMES)
from baselines.models import CCNN, LGC, OTB, ConfNet  # noqa: E402
from confbench.io.checkpoint import load_checkpoint  # noqa: E402

from conftest import need_shared  # noqa: E402

torch.set_num_threads(1)


def _d(h, w, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(1, 1, h, w, generator=g) * 60, torch.rand(1, 3, h, w, generator=g) * 255


def test_shapes():
    d, rgb = _d(48, 64)
    assert CCNN()(d).shape == (1, 1, 40, 56)
    assert ConfNet()(d, rgb).shape == (1, 1, 48, 64)
    assert LGC()(d, rgb).shape == (1, 1, 48, 64)
    o = OTB()(d)
    assert o.shape == (1, 1, 48, 64) and float(o.min()) >= 0 and float(o.max()) <= 1


def test_ccnn_fully_convolutional_equals_patchwise():
    torch.manual_seed(0)
    m = CCNN().eval()
    d, _ = _d(20, 23, seed=1)
    full = m(d)[0, 0]
    for (y, x) in [(0, 0), (5, 7), (11, 14)]:
        patch = d[:, :, y:y + 9, x:x + 9]
        assert torch.allclose(m(patch)[0, 0, 0, 0], full[y, x], atol=1e-6)


def test_ccnn_normalisation_inside():
    m = CCNN().eval()
    d, _ = _d(12, 12)
    m2 = CCNN(scale=1.0).eval()
    m2.load_state_dict(m.state_dict())
    assert torch.allclose(m(d), m2(d / 255.0), atol=1e-6)


@pytest.mark.parametrize("name", ["ccnn", "lgc", "otb"])
def test_onnx_export_equals_torch(name, tmp_path):
    import onnxruntime as ort

    from baselines.export import export_model

    torch.manual_seed(1)
    m = {"ccnn": CCNN, "lgc": LGC, "otb": OTB}[name]().eval()
    p = export_model(m, name, tmp_path / f"{name}.onnx")
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    s = ort.InferenceSession(str(p), so, providers=["CPUExecutionProvider"])
    d, rgb = _d(48, 96, seed=2)  # another size than the export example: dynamic H, W
    with torch.no_grad():
        ref = (m(d, rgb) if name == "lgc" else m(d)).numpy()
    feed = {"disparity": d.numpy()}
    if name == "lgc":
        feed["left_image"] = rgb.numpy()
    out = s.run(None, feed)[0]
    assert out.shape == ref.shape
    np.testing.assert_allclose(out, ref, atol=1e-5, rtol=0)


def test_training_resumes(tmp_path):
    need_shared("middlebury", "v2")
    from baselines.train import main

    out = tmp_path / "c.pt"
    main(["ccnn", "--out", str(out), "--minutes", "0.02", "--save-every", "1"])
    ck = load_checkpoint(out, backend="torch")  # the training layout loads without trust
    it1, el1 = ck["train"]["iteration"], ck["train"]["elapsed_s"]
    assert it1 > 0 and el1 >= 1.2
    main(["ccnn", "--out", str(out), "--minutes", "0.04"])
    ck2 = load_checkpoint(out, backend="torch")
    assert ck2["train"]["iteration"] > it1 and ck2["train"]["elapsed_s"] >= 2.4
    assert ck2["meta"]["frames"] == [f"{a}/{b}" for a, b in D.TRAIN_FRAMES]
