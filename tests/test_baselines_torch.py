"""PyTorch baselines (baselines/): shapes, ONNX export equality, label/cue helpers, resumable training."""
import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="unavailable runtime: torch (the [baselines] extra, several hundred MB) is not installed by .ci/run; CI must not need torch")
pytest.importorskip("onnx")

from baselines import data as D  # noqa: E402
from baselines.models import CCNN, LGC, OTB, ConfNet  # noqa: E402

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


# ------------------------------------------------------------------ label / cue helpers vs brute force
def test_correctness_labels():
    d = np.array([[1, 5, np.nan], [10, 2, 3]], np.float32)
    g = np.array([[1, 1, 1], [np.nan, 5, 6]], np.float32)
    lab, w = D.correctness_labels(d, g)
    np.testing.assert_array_equal(w, [[1, 1, 0], [0, 1, 1]])
    np.testing.assert_array_equal(lab, [[1, 0, 0], [0, 1, 1]])


def test_agreement_and_uniqueness_brute_force():
    rng = np.random.default_rng(0)
    d = rng.integers(0, 6, (9, 11)).astype(np.float32)
    d[2, 3] = np.nan
    cnt = D.agreement_count(d, 2, 1.0)
    z = np.nan_to_num(d)
    H, W = d.shape
    for y in range(H):
        for x in range(W):
            n = 0
            for dy in range(-2, 3):
                for dx in range(-2, 3):
                    if dy == dx == 0:
                        continue
                    yy, xx = y + dy, x + dx
                    v = z[yy, xx] if 0 <= yy < H and 0 <= xx < W else 0.0
                    n += abs(v - z[y, x]) < 1
            assert cnt[y, x] == n
    u = D.uniqueness_cue(d)
    for y in range(H):
        seen = set()
        for x in range(W):
            t = x - int(np.floor(z[y, x] + 0.5))
            assert u[y, x] == (t not in seen)
            seen.add(t)


def _ssim_dist_brute(x, y):
    H, W = x.shape
    out = np.zeros((H, W))
    for i in range(H):
        for j in range(W):
            a = x[max(0, i - 1):i + 2, max(0, j - 1):j + 2].astype(np.float64)
            b = y[max(0, i - 1):i + 2, max(0, j - 1):j + 2].astype(np.float64)
            mx, my = a.mean(), b.mean()
            sx, sy, sxy = (a * a).mean() - mx * mx, (b * b).mean() - my * my, (a * b).mean() - mx * my
            s = ((2 * mx * my + 1e-4) * (2 * sxy + 9e-4)) / ((mx * mx + my * my + 1e-4) * (sx + sy + 9e-4))
            out[i, j] = min(max((1 - s) / 2, 0), 1)
    return out


def test_texture_cue_brute_force():
    rng = np.random.default_rng(1)
    right = rng.integers(0, 256, (10, 30, 3)).astype(np.uint8)
    left = np.zeros_like(right)
    left[:, 5:] = right[:, :-5]  # true disparity 5
    disp = rng.choice([5.0, 9.0], size=(10, 30)).astype(np.float32)
    wr = D.warp_right_to_left(right, disp)
    ok = disp == 5
    ok[:, :9] = False  # x - d must stay inside the image
    np.testing.assert_allclose(wr[ok], right[:, :-5][ok[:, 5:]].astype(np.float32))
    l, r, w = left / 255.0, right / 255.0, wr / 255.0
    rep = sum(0.85 * _ssim_dist_brute(w[..., c], l[..., c]) + 0.15 * np.abs(w[..., c] - l[..., c]) for c in range(3))
    ide = sum(0.85 * _ssim_dist_brute(l[..., c], r[..., c]) + 0.15 * np.abs(l[..., c] - r[..., c]) for c in range(3))
    t = D.texture_cue(left, right, disp)
    sure = np.abs(rep - ide) > 1e-4  # away from float32 ties
    np.testing.assert_array_equal(t[sure], (ide > rep)[sure].astype(np.float32))
    assert sure.mean() > 0.9


def test_pfm_roundtrip(tmp_path):
    a = np.arange(12, dtype=np.float32).reshape(3, 4)
    p = tmp_path / "x.pfm"
    with open(p, "wb") as f:
        f.write(b"Pf\n4 3\n-1.0\n" + a[::-1].astype("<f4").tobytes())
    np.testing.assert_array_equal(D.read_pfm(p), a)
    (tmp_path / "bad.pfm").write_bytes(b"P6\n1 1\n255\n")
    from confbench.errors import FormatError

    with pytest.raises(FormatError, match="bad.pfm"):
        D.read_pfm(tmp_path / "bad.pfm")


def test_training_resumes(tmp_path):
    need_shared("middlebury", "v2")
    from baselines.train import main

    out = tmp_path / "c.pt"
    main(["ccnn", "--out", str(out), "--minutes", "0.02", "--save-every", "1"])
    ck = torch.load(out, weights_only=False)
    it1, el1 = ck["train"]["iteration"], ck["train"]["elapsed_s"]
    assert it1 > 0 and el1 >= 1.2
    main(["ccnn", "--out", str(out), "--minutes", "0.04"])
    ck2 = torch.load(out, weights_only=False)
    assert ck2["train"]["iteration"] > it1 and ck2["train"]["elapsed_s"] >= 2.4
    assert ck2["meta"]["frames"] == [f"{a}/{b}" for a, b in D.TRAIN_FRAMES]
