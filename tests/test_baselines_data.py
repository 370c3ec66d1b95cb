"""baselines/data.py (numpy and OpenCV only, no torch): training labels and cues against brute force,
the PFM reader."""
import numpy as np
import pytest

from baselines import data as D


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


