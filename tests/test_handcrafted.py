"""Hand-crafted confidence measures against per-pixel brute force written from their formulas."""
import math

import cv2
import numpy as np
import pytest

from confbench.errors import ConfigError, InputError, MissingInputError
from confbench.frame import Inputs
from confbench.methods import get_method
from confbench.methods import handcrafted as hc
from confbench.methods.base import METHODS

NAMES = hc.HANDCRAFTED_METHODS

# (H, W, radius): windows smaller than, comparable to and larger than the image
CASES = [(7, 9, 1), (8, 11, 2), (9, 13, 5), (5, 4, 3)]


def make_disp(H, W, seed, nan_frac=0.25):
    """Random disparities on a 0.5 px grid (ties, exact 1 px / 3 px differences) with NaN holes."""
    rng = np.random.default_rng(seed)
    d = (rng.integers(2, 24, size=(H, W)) * 0.5).astype(np.float32)
    d[rng.random((H, W)) < nan_frac] = np.nan
    d[0, 0] = np.nan  # an invalid corner
    d[H // 2, W // 2] = 7.0  # a valid centre
    return d


def window_values(d, y, x, r, with_centre=True):
    H, W = d.shape
    vals = []
    for yy in range(y - r, y + r + 1):
        for xx in range(x - r, x + r + 1):
            if not (0 <= yy < H and 0 <= xx < W):
                continue
            if not with_centre and (yy, xx) == (y, x):
                continue
            v = float(d[yy, xx])
            if math.isfinite(v):
                vals.append(v)
    return vals


def brute(d, fn):
    """Apply fn(y, x) at every valid pixel; NaN at invalid ones."""
    H, W = d.shape
    out = np.full((H, W), np.nan)
    for y in range(H):
        for x in range(W):
            if math.isfinite(float(d[y, x])):
                out[y, x] = fn(y, x)
    return out


def check(got, ref, atol=1e-5):
    assert got.dtype == np.float32 and got.shape == ref.shape
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
    np.testing.assert_allclose(got, ref, atol=atol, rtol=1e-5, equal_nan=True)


# --------------------------------------------------------------------------- windowed measures

@pytest.mark.parametrize("H,W,r", CASES)
@pytest.mark.parametrize("seed", [0, 1])
def test_da_brute(H, W, r, seed):
    d = make_disp(H, W, seed)

    def f(y, x):
        nb = window_values(d, y, x, r, with_centre=False)
        c = float(d[y, x])
        return sum(abs(v - c) <= 1.0 for v in nb) / len(nb) if nb else 0.0

    check(hc.disparity_agreement(d, radius=r), brute(d, f))


@pytest.mark.parametrize("H,W,r", CASES)
@pytest.mark.parametrize("seed", [0, 1])
def test_ds_brute(H, W, r, seed):
    d = make_disp(H, W, seed)

    def f(y, x):
        vals = window_values(d, y, x, r)
        return -math.log(len({math.floor(v + 0.5) for v in vals}) / len(vals))

    check(hc.disparity_scattering(d, radius=r), brute(d, f))


@pytest.mark.parametrize("H,W,r", CASES)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_median_mdd_med_brute(H, W, r, seed):
    d = make_disp(H, W, seed)
    d[1, 2] = 0.3  # non-grid values too
    med = brute(d, lambda y, x: float(np.median(window_values(d, y, x, r))))
    check(hc.window_median(d, radius=r), med)
    check(hc.median_deviation(d, radius=r), brute(d, lambda y, x: -abs(float(d[y, x]) - med[y, x])))
    check(hc.median_binary(d, radius=r), brute(d, lambda y, x: float(abs(float(d[y, x]) - med[y, x]) <= 3.0)))
    check(hc.median_binary(d, radius=r, threshold=1.0),
          brute(d, lambda y, x: float(abs(float(d[y, x]) - med[y, x]) <= 1.0)))


def test_median_continuous_values():
    """Random floats (no ties), bigger window than values: compares with numpy's median."""
    rng = np.random.default_rng(5)
    d = rng.normal(30, 5, size=(12, 14)).astype(np.float32)
    d[rng.random(d.shape) < 0.4] = np.nan
    for r in (1, 2, 5):
        ref = brute(d, lambda y, x: float(np.median(window_values(d, y, x, r))))
        check(hc.window_median(d, radius=r), ref)


@pytest.mark.parametrize("H,W,r", CASES)
@pytest.mark.parametrize("seed", [0, 1])
def test_var_dvar_rng_brute(H, W, r, seed):
    d = make_disp(H, W, seed)
    d += 100.0  # an offset that would hurt a naive E[d^2] - E[d]^2

    def var(y, x):
        v = window_values(d, y, x, r)
        m = sum(v) / len(v)
        return -sum((a - m) ** 2 for a in v) / len(v)

    def dvar(y, x):
        v = window_values(d, y, x, r)
        c = float(d[y, x])
        return -sum((a - c) ** 2 for a in v) / len(v)

    def rng_(y, x):
        v = window_values(d, y, x, r)
        return -(max(v) - min(v))

    check(hc.disparity_variance(d, radius=r), brute(d, var), atol=1e-4)
    check(hc.centre_deviation(d, radius=r), brute(d, dvar), atol=1e-4)
    check(hc.disparity_range(d, radius=r), brute(d, rng_))


# --------------------------------------------------------------------------- gradient / discontinuities

def _grad_1d(d, y, x, dy, dx):
    H, W = d.shape

    def get(yy, xx):
        if 0 <= yy < H and 0 <= xx < W and math.isfinite(float(d[yy, xx])):
            return float(d[yy, xx])
        return None

    c, n, p = float(d[y, x]), get(y + dy, x + dx), get(y - dy, x - dx)
    if n is not None and p is not None:
        return (n - p) / 2
    if n is not None:
        return n - c
    if p is not None:
        return c - p
    return 0.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dvm_brute(seed):
    d = make_disp(8, 10, seed, nan_frac=0.35)
    ref = brute(d, lambda y, x: -math.hypot(_grad_1d(d, y, x, 0, 1), _grad_1d(d, y, x, 1, 0)))
    check(hc.gradient_magnitude(d), ref)


def _disc_brute(d, t):
    H, W = d.shape
    m = np.zeros((H, W), bool)
    for y in range(H):
        for x in range(W):
            if not math.isfinite(float(d[y, x])):
                continue
            for yy, xx in ((y - 1, x), (y + 1, x), (y, x - 1), (y, x + 1)):
                if 0 <= yy < H and 0 <= xx < W and math.isfinite(float(d[yy, xx])):
                    if abs(float(d[yy, xx]) - float(d[y, x])) > t:
                        m[y, x] = True
    return m


def _dist_brute(mask, y, x):
    pts = np.argwhere(mask)
    if len(pts) == 0:
        return math.hypot(*mask.shape)
    return min(math.hypot(y - py, x - px) for py, px in pts)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("t", [1.0, 3.0])
def test_dtd_brute(seed, t):
    rng = np.random.default_rng(seed)
    d = np.full((10, 12), 10.0, np.float32)
    d[:, 7:] = 14.0  # a step
    d += (rng.integers(0, 3, size=d.shape) * 0.5).astype(np.float32)  # small jitter, some > 1 px
    d[rng.random(d.shape) < 0.2] = np.nan
    disc = _disc_brute(d, t)
    np.testing.assert_array_equal(hc.discontinuity_mask(d, t), disc)
    check(hc.distance_to_discontinuity(d, threshold=t), brute(d, lambda y, x: _dist_brute(disc, y, x)))
    check(hc.distance_to_discontinuity(d, threshold=t, saturate=2.5),
          brute(d, lambda y, x: min(2.5, _dist_brute(disc, y, x))))


def test_dtd_no_discontinuity():
    d = np.full((5, 6), 3.0, np.float32)
    np.testing.assert_allclose(hc.distance_to_discontinuity(d), math.hypot(5, 6), rtol=1e-6)


def test_db_dlb_brute():
    d = make_disp(7, 11, 3)
    H, W = d.shape
    check(hc.distance_to_border(d), brute(d, lambda y, x: min(x, y, W - 1 - x, H - 1 - y)))
    check(hc.distance_to_border(d, saturate=2), brute(d, lambda y, x: min(2, x, y, W - 1 - x, H - 1 - y)))
    dmax = math.ceil(np.nanmax(d))
    check(hc.distance_to_left_border(d), brute(d, lambda y, x: min(x, dmax)))
    check(hc.distance_to_left_border(d, saturate=4), brute(d, lambda y, x: min(x, 4)))
    # the registered method saturates at the frame's ndisp when known
    inp = Inputs(disparity=d, ndisp=3)
    check(get_method("dlb")(inp), brute(d, lambda y, x: min(x, 3)))
    check(get_method("dlb")(Inputs(disparity=d)), brute(d, lambda y, x: min(x, dmax)))


# --------------------------------------------------------------------------- left / right

def _lrc_brute(dl, dr, interp):
    H, W = dl.shape

    def f(y, x):
        xr = x - float(dl[y, x])
        if interp == "nearest":
            j = math.floor(xr + 0.5)
            if not 0 <= j <= W - 1:
                return math.nan
            v = float(dr[y, j])
        else:
            x0 = math.floor(xr)
            w = xr - x0
            if w == 0:
                if not 0 <= x0 <= W - 1:
                    return math.nan
                v = float(dr[y, x0])
            else:
                if not (0 <= x0 and x0 + 1 <= W - 1):
                    return math.nan
                v = (1 - w) * float(dr[y, x0]) + w * float(dr[y, x0 + 1])
        return -abs(float(dl[y, x]) - v)  # NaN if the right value is invalid

    return brute(dl, f)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("interp", ["nearest", "linear"])
def test_lrc_brute(seed, interp):
    rng = np.random.default_rng(seed)
    H, W = 6, 16
    dl = (rng.random((H, W)) * 6 + 0.2).astype(np.float32)
    dl[:, 3] = np.round(dl[:, 3])  # integer disparities: exact columns, half-way cases
    dl[:, 4] = np.floor(dl[:, 4]) + 0.5
    dl[rng.random((H, W)) < 0.15] = np.nan
    # non-positive values (kept by keep_nonpositive loaders) reach past the right edge
    dl[0, -4:] = [-1.0, -0.5, -0.7, 0.0]
    dl[1, -1] = -0.7
    dr = (rng.random((H, W)) * 6 + 0.2).astype(np.float32)
    dr[:2, -3:] = 1.0
    dr[rng.random((H, W)) < 0.15] = np.nan
    ref = _lrc_brute(dl, dr, interp)
    assert np.isnan(ref[np.isfinite(dl)]).any()  # out-of-range / invalid matches are exercised
    check(hc.left_right_consistency(dl, dr, interp=interp), ref)


def test_lrc_consistent_pair_is_zero():
    """A right map warped exactly from a fronto-parallel left map: LRC = 0 wherever the match exists."""
    H, W = 4, 20
    dl = np.full((H, W), 5.0, np.float32)
    dr = np.full((H, W), 5.0, np.float32)
    c = hc.left_right_consistency(dl, dr)
    assert np.all(np.isnan(c[:, :5])) and np.all(c[:, 5:] == 0)


def _ucd_brute(d):
    W = d.shape[1]

    def f(y, x):
        t = math.floor(x - float(d[y, x]) + 0.5)
        c = sum(1 for xx in range(W) if math.isfinite(float(d[y, xx]))
                and math.floor(xx - float(d[y, xx]) + 0.5) == t)
        return -(c - 1)

    return brute(d, f)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ucd_brute(seed):
    rng = np.random.default_rng(seed)
    H, W = 5, 14
    d = (rng.integers(0, 10, size=(H, W)) + rng.random((H, W)) * 0.9).astype(np.float32)
    d[rng.random((H, W)) < 0.2] = np.nan
    ref = _ucd_brute(d)
    assert (ref < 0).any()  # collisions happen
    check(hc.uniqueness_disparity(d), ref)
    # a wild value forces the sparse counting path
    d[0, 5] = 1e6
    check(hc.uniqueness_disparity(d), _ucd_brute(d))


# --------------------------------------------------------------------------- image-based

def _image(H, W, seed):
    rng = np.random.default_rng(seed)
    im = np.zeros((H, W, 3), np.uint8)
    im[:, W // 2:] = 200
    im[H // 3:, : W // 3] = 90
    im[:2, :] = rng.integers(0, 255, size=(2, W, 3))
    return im


@pytest.mark.parametrize("seed", [0, 1])
def test_dte_brute(seed):
    H, W = 12, 16
    im = _image(H, W, seed)
    d = make_disp(H, W, seed)
    edges = cv2.Canny(cv2.cvtColor(im, cv2.COLOR_RGB2GRAY), 50, 150) > 0
    assert edges.any()
    check(hc.distance_to_edges(d, im), brute(d, lambda y, x: _dist_brute(edges, y, x)))


def test_dte_finds_the_step():
    """Edges of a vertical step lie next to the step, so distance grows with |x - step|."""
    H, W = 10, 30
    im = np.zeros((H, W, 3), np.uint8)
    im[:, 15:] = 255
    d = np.full((H, W), 4.0, np.float32)
    c = hc.distance_to_edges(d, im)
    row = c[5]
    assert row[14:16].min() == 0
    assert row[0] > row[10] > row[14] and row[29] > row[20] > row[15]


def _sobel_mag_brute(g):
    H, W = g.shape
    kx = [[-1, 0, 1], [-2, 0, 2], [-1, 0, 1]]
    out = np.zeros((H, W))
    for y in range(H):
        for x in range(W):
            sx = sy = 0.0
            for i in range(3):
                for j in range(3):
                    v = float(g[min(max(y + i - 1, 0), H - 1), min(max(x + j - 1, 0), W - 1)])
                    sx += kx[i][j] * v
                    sy += kx[j][i] * v
            out[y, x] = math.hypot(sx, sy) / 8
    return out


@pytest.mark.parametrize("r", [1, 3])
def test_tex_brute(r):
    H, W = 9, 12
    rng = np.random.default_rng(r)
    im = rng.integers(0, 256, size=(H, W, 3)).astype(np.uint8)
    g = cv2.cvtColor(im, cv2.COLOR_RGB2GRAY)
    mag = _sobel_mag_brute(g)
    d = make_disp(H, W, r)

    def f(y, x):
        v = [mag[yy, xx] for yy in range(max(0, y - r), min(H, y + r + 1))
             for xx in range(max(0, x - r), min(W, x + r + 1))]
        return sum(v) / len(v)

    check(hc.image_texture(d, im, radius=r), brute(d, f), atol=1e-3)
    # grey input is accepted too
    check(hc.image_texture(d, g, radius=r), brute(d, f), atol=1e-3)


# --------------------------------------------------------------------------- registry, shapes, orientation

def _inputs(d, seed=0, img=None):
    rng = np.random.default_rng(seed)
    if img is None:
        img = rng.integers(0, 256, size=d.shape + (3,)).astype(np.uint8)
    return Inputs(disparity=d, right_disparity=d.copy(), left_image=img, frame_id="f0", dataset="synthetic")


def test_registry_and_shapes():
    assert len(NAMES) >= 12
    d = make_disp(13, 17, 4)
    inp = _inputs(d)
    for name in NAMES:
        m = get_method(name)
        assert METHODS.meta(name)["family"] == "hand-crafted"
        assert m.higher_is_better is True
        assert "disparity" in m.needs and m.needs <= set(Inputs.KNOWN_NEEDS)
        c = m(inp)
        assert c.dtype == np.float32 and c.shape == d.shape, name
        # invalid centre -> NaN (least confident); valid pixels mostly finite
        assert np.all(np.isnan(c[~np.isfinite(d)])), name
        assert np.isfinite(c[np.isfinite(d)]).mean() > 0.5, name
    assert get_method("lrc").needs == {"disparity", "right_disparity"}
    assert get_method("dte").needs == {"disparity", "left_image"}
    assert get_method("da", radius=2).params["radius"] == 2


def _noisy_plane(seed=0):
    """A slanted plane with a noisy square in the middle; returns (disp, noisy_mask, clean_mask)."""
    rng = np.random.default_rng(seed)
    H, W = 60, 90
    y, x = np.mgrid[0:H, 0:W]
    d = (20 + 0.05 * x + 0.1 * y).astype(np.float32)
    noisy = np.zeros((H, W), bool)
    noisy[20:40, 35:60] = True
    d[noisy] += rng.normal(0, 4, size=noisy.sum()).astype(np.float32)
    clean = np.zeros((H, W), bool)
    clean[5:15, 50:85] = True  # away from the noisy square and the left band
    return d, noisy, clean


@pytest.mark.parametrize("name", ["da", "ds", "mdd", "med", "var", "dvar", "rng", "dvm", "dtd", "ucd"])
def test_noisy_region_is_less_confident(name):
    d, noisy, clean = _noisy_plane()
    c = get_method(name)(_inputs(d))
    assert np.nanmean(c[noisy]) < np.nanmean(c[clean]), name


def test_lrc_orientation():
    d, noisy, clean = _noisy_plane()
    dr = (20 + 0.05 * np.arange(90) + 0.1 * np.arange(60)[:, None]).astype(np.float32)  # ~ clean right map
    c = get_method("lrc")(Inputs(disparity=d, right_disparity=dr))
    assert np.nanmean(c[noisy]) < np.nanmean(c[clean]) <= 0


def test_tex_orientation():
    d = np.full((40, 60), 10.0, np.float32)
    rng = np.random.default_rng(0)
    img = np.full((40, 60, 3), 128, np.uint8)
    img[:, 30:] = rng.integers(0, 256, size=(40, 30, 3))
    c = get_method("tex")(_inputs(d, img=img))
    assert c[:, 40:].mean() > c[:, :20].mean()


def test_distance_orientations():
    d = np.full((20, 40), 8.0, np.float32)
    assert (np.diff(get_method("dlb")(_inputs(d))[0, :8]) > 0).all()
    db = get_method("db")(_inputs(d))
    assert db[10, 20] > db[1, 20] and db[0].max() == 0


# --------------------------------------------------------------------------- errors

def test_errors():
    d = make_disp(6, 7, 0)
    with pytest.raises(InputError, match="2-D"):
        hc.disparity_agreement(np.zeros((3, 4, 2), np.float32))
    with pytest.raises(ConfigError, match="radius"):
        hc.disparity_variance(d, radius=0)
    with pytest.raises(ConfigError, match="radius"):
        get_method("ds", radius=2.5)(Inputs(disparity=d))
    with pytest.raises(InputError, match="right_disparity.*shape"):
        hc.left_right_consistency(d, d[:, :-1])
    with pytest.raises(ConfigError, match="interp"):
        hc.left_right_consistency(d, d, interp="cubic")
    with pytest.raises(InputError, match="synthetic/f0.*left_image.*size"):
        get_method("dte")(_inputs(d, img=np.zeros((6, 8, 3), np.uint8)))
    with pytest.raises(InputError, match="uint8"):
        hc.image_texture(d, np.zeros((6, 7, 3), np.float32))
    with pytest.raises(MissingInputError, match="right_disparity"):
        get_method("lrc")(Inputs(disparity=d))


def test_all_invalid():
    d = np.full((4, 5), np.nan, np.float32)
    for name in NAMES:
        c = get_method(name)(_inputs(d))
        assert c.shape == d.shape and np.isnan(c).all(), name
