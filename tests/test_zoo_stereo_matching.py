"""The ``stereo_matching`` (PyPI, 0.2.0) route: its ONNX export -> ``confbench predict`` conventions.

A randomly initialised CREStereo of that library (no weights, nothing downloaded) is exported
with the library's own ``export_onnx`` at a fixed 64 x 128 and run by confbench's
:class:`~confbench.inputs.onnx_stereo.StereoNet` with ``preset="generic", normalize="imagenet"``
(the library's exports take ``left_values``/``right_values`` ImageNet-normalised RGB and return
N x H x W disparity). The result must equal the library's own PyTorch forward on the same images
with the documented geometry: native size, replicate-padding split evenly then cropped (image
smaller than the model), bilinear resize with the disparity rescaled by W / 128 (larger image).

CI checks the same conventions without torch against tests/golden/zoo_stereo_matching (an ONNX
written by the library's export_onnx; tests/test_torch_goldens.py). This test skips without
``stereo_matching`` and torch (it is not a confbench dependency: its requirements,
opencv-python, open3d, torchvision, clash with confbench's opencv-python-headless and a CPU torch;
see baselines/README.md, "stereo_matching zoo route"). Run it from a separate environment::

    python -m venv --system-site-packages /tmp/zoo
    /tmp/zoo/bin/pip install --no-deps stereo_matching==0.2.0 einops huggingface-hub
    /tmp/zoo/bin/python -m pytest -q tests/test_zoo_stereo_matching.py
"""
import numpy as np
import pytest

torch = pytest.importorskip("torch", reason=(
    "unavailable runtime: torch (the [baselines] extra, several hundred MB) is not installed by .ci/run; "
    "covered by tests/golden/zoo_stereo_matching (tests/test_torch_goldens.py::test_stereo_matching_export_through_confbench_predict)"))
pytest.importorskip("stereo_matching", reason=(
    "unavailable runtime: the stereo_matching library (its requirements clash with confbench's; separate "
    "environment); covered by tests/golden/zoo_stereo_matching (tests/test_torch_goldens.py::test_stereo_matching_export_through_confbench_predict)"))

H, W = 64, 128


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    import cv2  # noqa: F401

    from stereo_matching.export import export_onnx
    from stereo_matching.models.crestereo.configuration_crestereo import CREStereoConfig
    from stereo_matching.models.crestereo.modeling_crestereo import CREStereoModel

    torch.manual_seed(0)
    torch.set_num_threads(2)
    cfg = CREStereoConfig()
    model = CREStereoModel(cfg).eval()
    path = export_onnx(model, tmp_path_factory.mktemp("zoo") / "crestereo.onnx", input_height=H, input_width=W)
    return model, cfg, path


def _pair(h, w, seed):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    base = 127 + 60 * np.sin(xx / 5.0 + rng.uniform(0, 6)) * np.cos(yy / 7.0)
    left = np.clip(np.stack([base, np.roll(base, 3, axis=0), 255 - base], -1)
                   + rng.normal(0, 8, (h, w, 3)), 0, 255).astype(np.uint8)
    right = np.roll(left, -4, axis=1)
    return left, right


def _torch_disparity(model, cfg, left, right):
    """The library's forward on (H, W, 3) uint8 RGB images, ImageNet-normalised (its documented input)."""
    mean = np.asarray(cfg.mean, np.float32)
    std = np.asarray(cfg.std, np.float32)

    def t(img):
        return torch.from_numpy(((img.astype(np.float32) / 255.0 - mean) / std).transpose(2, 0, 1)[None].copy())

    with torch.no_grad():
        return model(t(left), t(right))[0].numpy()


@pytest.mark.parametrize("h,w,mode", [(64, 128, "native"), (50, 120, "pad"), (96, 200, "resize")])
def test_library_export_through_confbench_predict(exported, h, w, mode):
    import cv2

    from confbench.inputs.onnx_stereo import StereoNet

    model, cfg, path = exported
    net = StereoNet(path, "generic", normalize="imagenet")
    assert net.plan(h, w)["mode"] == mode
    left, right = _pair(h, w, seed=h)
    got = net.predict(left, right)
    assert got.shape == (h, w) and got.dtype == np.float32
    if mode == "native":
        want = _torch_disparity(model, cfg, left, right)
    elif mode == "pad":
        t, l = (H - h) // 2, (W - w) // 2
        pad = lambda im: cv2.copyMakeBorder(im, t, H - h - t, l, W - w - l, cv2.BORDER_REPLICATE)  # noqa: E731
        want = _torch_disparity(model, cfg, pad(left), pad(right))[t:t + h, l:l + w]
    else:
        rs = lambda im: cv2.resize(im, (W, H), interpolation=cv2.INTER_LINEAR)  # noqa: E731
        small = _torch_disparity(model, cfg, rs(left), rs(right))
        want = cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR) * np.float32(w / W)
    assert np.ptp(want) > 0  # a random network still gives a non-constant map
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-3 * max(1.0, float(np.abs(want).max())))
