"""Round trips and malformed files for every reader/writer in confbench.io."""
import struct

import cv2
import numpy as np
import pytest

from confbench.errors import ConfigError, FormatError
from confbench.io import (image_size, read_disparity, read_image, read_kitti_png, read_mask, read_npy, read_npz,
                          read_pfm, read_scaled_png, read_tiff, write_disparity, write_kitti_png, write_pfm)
from confbench.io.png import encode_kitti

RNG = np.random.default_rng(0)


def _pfm_bytes(arr, little=True, header=None):
    a = np.asarray(arr, np.float32)
    h, w = a.shape[:2]
    magic = "PF" if a.ndim == 3 else "Pf"
    header = header if header is not None else f"{magic}\n{w} {h}\n{-1.0 if little else 1.0}\n"
    return header.encode() + np.ascontiguousarray(a[::-1], "<f4" if little else ">f4").tobytes()


# ---------------------------------------------------------------- PFM
@pytest.mark.parametrize("little", [True, False])
@pytest.mark.parametrize("shape", [(5, 7), (4, 3, 3)])
def test_pfm_both_endiannesses_hand_built(tmp_path, little, shape):
    a = RNG.normal(size=shape).astype(np.float32)
    p = tmp_path / "x.pfm"
    p.write_bytes(_pfm_bytes(a, little))
    b = read_pfm(p)
    assert b.dtype == np.float32 and b.shape == shape
    np.testing.assert_array_equal(a, b)


def test_pfm_rows_are_bottom_to_top(tmp_path):
    # first stored row = bottom row: build bytes by hand without the helper
    p = tmp_path / "rows.pfm"
    p.write_bytes(b"Pf\n2 2\n-1\n" + struct.pack("<4f", 1, 2, 3, 4))
    np.testing.assert_array_equal(read_pfm(p), [[3, 4], [1, 2]])


def test_pfm_comments_and_whitespace(tmp_path):
    a = np.arange(6, dtype=np.float32).reshape(2, 3)
    p = tmp_path / "c.pfm"
    body = np.ascontiguousarray(a[::-1], ">f4").tobytes()
    p.write_bytes(b"Pf\n# a comment\n  3\t2 # dims\n#another\n0.5\n" + body)
    np.testing.assert_array_equal(read_pfm(p), a)
    p.write_bytes(b"Pf 3 2 -1.0\r\n" + np.ascontiguousarray(a[::-1], "<f4").tobytes())
    np.testing.assert_array_equal(read_pfm(p), a)


def test_pfm_write_roundtrip_is_little_endian_and_atomic(tmp_path):
    a = RNG.normal(size=(6, 9)).astype(np.float32)
    a[0, 0], a[1, 1] = np.nan, np.inf
    p = tmp_path / "sub" / "w.pfm"
    write_pfm(p, a)
    raw = p.read_bytes()
    assert raw.startswith(b"Pf\n9 6\n-1.0\n")
    np.testing.assert_array_equal(read_pfm(p), a)
    assert [q.name for q in p.parent.iterdir()] == ["w.pfm"]  # no temp file left
    c = RNG.normal(size=(3, 4, 3)).astype(np.float32)
    write_pfm(p, c)
    np.testing.assert_array_equal(read_pfm(p), c)
    with pytest.raises(FormatError):
        write_pfm(p, np.zeros((2, 2, 2)))


@pytest.mark.parametrize("data,problem", [
    (b"P6\n2 2\n255\n" + b"\0" * 12, "bad PFM header"),
    (b"Pf\n2\n", "header token"),
    (b"Pf\nx 2\n-1\n" + b"\0" * 16, "dimensions"),
    (b"Pf\n0 2\n-1\n", "dimensions"),
    (b"Pf\n-2 2\n-1\n", "dimensions"),
    (b"Pf\n2 2\n0\n" + b"\0" * 16, "scale"),
    (b"Pf\n2 2\nabc\n" + b"\0" * 16, "scale"),
    (b"Pf\n2 2\n-1\n" + b"\0" * 15, "truncated"),
    (b"Pf\n2 2\n-1\n" + b"\0" * 17, "trailing"),
    (b"PF\n2 2\n-1\n" + b"\0" * 16, "wrong channel count"),
    (b"Pf\n2 2\n-1\n" + b"\0" * 48, "wrong channel count"),
    (b"", "bad PFM header"),
])
def test_pfm_malformed(tmp_path, data, problem):
    p = tmp_path / "bad.pfm"
    p.write_bytes(data)
    with pytest.raises(FormatError) as ei:
        read_pfm(p)
    assert problem in ei.value.problem and ei.value.path == p


def test_missing_file_is_format_error(tmp_path):
    with pytest.raises(FormatError, match="not found"):
        read_pfm(tmp_path / "nope.pfm")
    with pytest.raises(FormatError, match="not found"):
        read_disparity(tmp_path / "nope.png")


# ---------------------------------------------------------------- KITTI PNG
def test_kitti_encoding_rule_bruteforce():
    d = np.array([[np.nan, -1.0, 0.0, 1e-4, 1 / 512, 3 / 512, 10.0, 255.99, 300.0, np.inf]])
    raw = encode_kitti(d)
    expect = []
    for v in d[0]:
        if not np.isfinite(v) or v <= 0:
            expect.append(0)
        else:
            expect.append(min(max(int(round(v * 256)), 1), 65535))
    assert raw.dtype == np.uint16 and raw[0].tolist() == expect
    assert expect[3] == 1 and expect[8] == 65535  # tiny positive -> 1, big -> clipped


def test_kitti_png_roundtrip(tmp_path):
    d = RNG.uniform(0.5, 200, size=(7, 11)).astype(np.float32)
    d[0, :3] = np.nan
    d[1, 0] = -3
    p = tmp_path / "k.png"
    write_kitti_png(p, d)
    raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16
    np.testing.assert_array_equal(raw, encode_kitti(d))
    back = read_kitti_png(p)
    assert back.dtype == np.float32
    assert np.isnan(back[0, :3]).all() and np.isnan(back[1, 0])
    ok = np.isfinite(d) & (d > 0)
    assert np.abs(back[ok] - d[ok]).max() <= 0.5 / 256 + 1e-6
    np.testing.assert_array_equal(read_disparity(p), back)


def test_kitti_refuses_colour_and_8bit(tmp_path):
    p = tmp_path / "jet.png"
    cv2.imwrite(str(p), RNG.integers(0, 255, (5, 6, 3), dtype=np.uint8))
    with pytest.raises(FormatError, match="colour-mapped visualisation \\(3-channel 8-bit\\)"):
        read_kitti_png(p)
    with pytest.raises(FormatError, match="colour-mapped"):
        read_disparity(p, fmt="png", scale=1)
    cv2.imwrite(str(p), RNG.integers(0, 255, (5, 6, 4), dtype=np.uint8))
    with pytest.raises(FormatError, match="4-channel 8-bit"):
        read_disparity(p)
    cv2.imwrite(str(p), RNG.integers(0, 255, (5, 6), dtype=np.uint8))
    with pytest.raises(FormatError, match="16-bit"):
        read_kitti_png(p)


def test_scaled_png_invalid_and_zero(tmp_path):
    raw = np.array([[0, 1, 2, 65535], [100, 200, 300, 65534]], np.uint16)
    p = tmp_path / "s.png"
    cv2.imwrite(str(p), raw)
    d = read_scaled_png(p, scale=1, invalid=65535)
    exp = raw.astype(np.float32)
    exp[raw == 0] = np.nan
    exp[raw == 65535] = np.nan
    np.testing.assert_array_equal(d, exp)
    np.testing.assert_allclose(read_scaled_png(p, 32)[1], raw[1] / 32.0)
    # 3 identical channels (Middlebury tsukuba GT) are accepted
    g = np.array([[0, 16, 32]], np.uint8)
    cv2.imwrite(str(p), np.repeat(g[..., None], 3, 2))
    np.testing.assert_array_equal(read_scaled_png(p, 16), [[np.nan, 1, 2]])
    with pytest.raises(ConfigError):
        read_scaled_png(p, 0)
    # zero kept for non-disparity maps
    assert read_scaled_png(p, 16, zero_invalid=False)[0, 0] == 0


# ---------------------------------------------------------------- arrays
def test_npy_npz_roundtrip(tmp_path):
    a = RNG.normal(size=(4, 5)).astype(np.float32)
    np.save(tmp_path / "a.npy", a)
    np.testing.assert_array_equal(read_npy(tmp_path / "a.npy"), a)
    np.save(tmp_path / "f.npy", np.asfortranarray(a.astype(np.float64)))
    np.testing.assert_array_equal(read_npy(tmp_path / "f.npy"), a.astype(np.float64))
    np.savez(tmp_path / "one.npz", whatever=a)
    np.testing.assert_array_equal(read_npz(tmp_path / "one.npz"), a)
    np.savez(tmp_path / "two.npz", conf=a * 0, disp=a)
    np.testing.assert_array_equal(read_npz(tmp_path / "two.npz"), a)
    np.savez(tmp_path / "three.npz", b=a * 2, c=a)
    np.testing.assert_array_equal(read_npz(tmp_path / "three.npz"), a * 2)
    np.save(tmp_path / "sq.npy", a[None, :, :, None])
    d = read_disparity(tmp_path / "sq.npy")
    assert d.shape == (4, 5)


def test_npy_refuses_pickle_and_truncation(tmp_path):
    np.save(tmp_path / "o.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(FormatError, match="not a real number type"):
        read_npy(tmp_path / "o.npy")
    np.save(tmp_path / "t.npy", np.zeros((100, 100), np.float32))
    b = (tmp_path / "t.npy").read_bytes()
    (tmp_path / "t.npy").write_bytes(b[:-10])
    with pytest.raises(FormatError, match="truncated"):
        read_npy(tmp_path / "t.npy")
    np.save(tmp_path / "3d.npy", np.zeros((2, 3, 4), np.float32))
    with pytest.raises(FormatError, match="single \\(H, W\\) map"):
        read_disparity(tmp_path / "3d.npy")


def test_float_tiff(tmp_path):
    a = RNG.uniform(1, 50, (6, 8)).astype(np.float32)
    p = tmp_path / "a.tif"
    assert cv2.imwrite(str(p), a)
    np.testing.assert_array_equal(read_tiff(p), a)
    np.testing.assert_array_equal(read_disparity(p), a)


# ---------------------------------------------------------------- images / masks
def test_read_image_variants(tmp_path):
    rgb = RNG.integers(0, 255, (4, 5, 3), dtype=np.uint8)
    p = tmp_path / "c.png"
    cv2.imwrite(str(p), rgb[:, :, ::-1])  # cv2 writes BGR
    np.testing.assert_array_equal(read_image(p), rgb)
    cv2.imwrite(str(p), np.dstack([rgb[:, :, ::-1], np.full((4, 5), 7, np.uint8)]))
    np.testing.assert_array_equal(read_image(p), rgb)
    g = RNG.integers(0, 255, (4, 5), dtype=np.uint8)
    cv2.imwrite(str(p), g)
    out = read_image(p)
    assert out.shape == (4, 5, 3) and (out == g[..., None]).all()
    g16 = np.array([[0, 257, 65535, 32896]], np.uint16)
    cv2.imwrite(str(p), g16)
    assert read_image(p)[0, :, 0].tolist() == [0, 1, 255, 128]
    assert image_size(p) == (1, 4)
    p.write_bytes(b"garbage")
    with pytest.raises(FormatError):
        read_image(p)


def test_read_mask(tmp_path):
    m = np.array([[255, 128, 0], [0, 255, 128]], np.uint8)
    p = tmp_path / "m.png"
    cv2.imwrite(str(p), m)
    np.testing.assert_array_equal(read_mask(p), m == 255)
    np.testing.assert_array_equal(read_mask(p, (0,)), m == 0)
    np.testing.assert_array_equal(read_mask(p, (128, 255)), m > 0)
    k = tmp_path / "k.png"
    write_kitti_png(k, np.array([[np.nan, 1.0, 2.0]]))
    np.testing.assert_array_equal(read_mask(k, fmt="kitti-valid"), [[False, True, True]])
    np.save(tmp_path / "b.npy", m == 128)
    np.testing.assert_array_equal(read_mask(tmp_path / "b.npy", fmt="npy"), m == 128)
    with pytest.raises(ConfigError):
        read_mask(p, fmt="bmp")


# ---------------------------------------------------------------- read_disparity rules
def test_read_disparity_rules(tmp_path):
    a = np.array([[1.5, 0.0, -2.0, np.inf, np.nan, 7.0]], np.float32)
    p = tmp_path / "a.pfm"
    write_pfm(p, a)
    d = read_disparity(p)
    assert d.dtype == np.float32
    np.testing.assert_array_equal(d, [[1.5, np.nan, np.nan, np.nan, np.nan, 7.0]])
    np.testing.assert_array_equal(read_disparity(p, scale=2.0), [[0.75, np.nan, np.nan, np.nan, np.nan, 3.5]])
    np.testing.assert_array_equal(read_disparity(p, invalid=7.0), [[1.5] + [np.nan] * 5])


def test_all_negative_suggests_negate(tmp_path):
    p = tmp_path / "raft.npy"
    np.save(p, -RNG.uniform(1, 9, (3, 4)).astype(np.float32))
    with pytest.raises(FormatError, match="negate=True"):
        read_disparity(p)
    d = read_disparity(p, negate=True)
    assert (d > 0).all()
    np.save(p, RNG.uniform(1, 9, (3, 4)).astype(np.float32))
    with pytest.raises(FormatError, match="drop negate"):
        read_disparity(p, negate=True)


def test_auto_format_rule(tmp_path):
    raw = np.array([[512, 0, 65535]], np.uint16)
    p = tmp_path / "x.png"
    cv2.imwrite(str(p), raw)
    np.testing.assert_array_equal(read_disparity(p), [[2.0, np.nan, 65535 / 256]])
    np.testing.assert_array_equal(read_disparity(p, scale=1, invalid=65535), [[512, np.nan, np.nan]])
    np.testing.assert_array_equal(read_disparity(p, scale=32), [[16, np.nan, 65535 / 32]])
    with pytest.raises(FormatError, match="suffix"):
        read_disparity(tmp_path / "x.bmp")
    with pytest.raises(ConfigError):
        read_disparity(p, fmt="jpeg")
    with pytest.raises(ConfigError):
        read_disparity(p, fmt="kitti", scale=2)


@pytest.mark.parametrize("suffix", [".pfm", ".png", ".npy"])
def test_write_disparity_roundtrip(tmp_path, suffix):
    d = RNG.uniform(0.5, 100, (5, 6)).astype(np.float32)
    d[2, 3] = np.nan
    d[0, 0] = 0
    p = tmp_path / f"d{suffix}"
    write_disparity(p, d)
    back = read_disparity(p)
    assert back.dtype == np.float32 and back.shape == d.shape
    ok = np.isfinite(d) & (d > 0)
    np.testing.assert_array_equal(np.isfinite(back), ok)
    tol = 0.5 / 256 + 1e-6 if suffix == ".png" else 0
    assert np.abs(back[ok] - d[ok]).max() <= tol
    with pytest.raises(FormatError):
        write_disparity(tmp_path / "d.jpg", d)
