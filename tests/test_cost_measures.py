"""Cost-curve measures against per-pixel brute force written from their definitions."""
import math

import numpy as np
import pytest

from test_cost_reference import box_volume, neighbour_pair, raw_volume, stats

from confbench.errors import ConfigError, MissingInputError
from confbench.frame import Inputs
from confbench.methods import get_method, method_names
from confbench.methods import cost_measures as cm


def _volume(D=9, H=5, W=13, seed=0, left=True):
    """Quantised random costs (ties and plateaus happen), +inf where the partner leaves the image,
    plus a few hand-made curves: unimodal (no second local minimum), flat, two equal minima."""
    rng = np.random.default_rng(seed)
    v = (rng.integers(0, 12, (D, H, W)) / 8.0).astype(np.float32)
    v[:, 0, W - 1] = np.abs(np.arange(D) - 4) * 0.25 + 0.1     # one valley at d = 4
    v[:, 1, W - 1] = 0.5                                        # flat
    v[:, 2, W - 1] = [1, 0.2, 1, 1, 0.2, 1, 1, 1, 1][:D]         # two equal minima
    for d in range(D):
        if left:
            v[d, :, :d] = np.inf
        else:
            v[d, :, W - d:] = np.inf
    return v


def _inputs(**kw):
    cv = kw.pop("cost_volume")
    disp = np.ones(cv.shape[1:], np.float32)
    return Inputs(disparity=kw.pop("disparity", disp), cost_volume=cv, **kw)


def _per_pixel(cv, f):
    D, H, W = cv.shape
    out = np.full((H, W), np.nan)
    for y in range(H):
        for x in range(W):
            s = stats([float(c) for c in cv[:, y, x]])
            if s is not None:
                r = f([float(c) for c in cv[:, y, x]], s)
                out[y, x] = np.nan if r is None else r
    return out


def _check(name, ref, cv=None, rtol=1e-5, atol=1e-6, **params):
    cv = _volume() if cv is None else cv
    got = get_method(name, **params)(_inputs(cost_volume=cv))
    want = _per_pixel(cv, ref)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want), err_msg=f"{name}: NaN pattern")
    ok = ~np.isnan(want)
    np.testing.assert_allclose(got[ok], want[ok], rtol=rtol, atol=atol, err_msg=name)
    return got


EPS = 1e-3


def _second(s):
    return None if s["c2"] is None else s["c2"]


REFS = {
    "msm": lambda c, s: -s["c1"],
    "cur": lambda c, s: (lambda a: None if a[0] is None else a[0] + a[1] - 2 * s["c1"])(neighbour_pair(c, s["d1"])),
    "lc": lambda c, s: (lambda a: None if a[0] is None else max(a) - s["c1"])(neighbour_pair(c, s["d1"])),
    "pkr": lambda c, s: None if s["c2"] is None else (s["c2m"] + EPS) / (s["c1"] + EPS),
    "pkrn": lambda c, s: None if s["c2"] is None else (s["c2"] + EPS) / (s["c1"] + EPS),
    "mm": lambda c, s: None if s["c2"] is None else s["c2m"] - s["c1"],
    "mmn": lambda c, s: None if s["c2"] is None else s["c2"] - s["c1"],
    "wmn": lambda c, s: None if s["c2"] is None else ((s["c2m"] - s["c1"]) / s["csum"] if s["csum"] > 0 else 0.0),
    "wmnn": lambda c, s: None if s["c2"] is None else ((s["c2"] - s["c1"]) / s["csum"] if s["csum"] > 0 else 0.0),
    "mlm": lambda c, s: math.exp(-s["c1"] / (2 * 0.3 ** 2)) / sum(math.exp(-c[d] / (2 * 0.3 ** 2)) for d in s["fin"]),
    "aml": lambda c, s: 1.0 / sum(math.exp(-(c[d] - s["c1"]) ** 2 / (2 * 0.2 ** 2)) for d in s["fin"]),
    "per": lambda c, s: -sum(math.exp(-(s["c1"] - c[d]) ** 2 / 0.1 ** 2) for d in s["fin"] if d != s["d1"]),
    "nem": lambda c, s: (lambda p: sum(q * math.log(q) for q in p if q > 0))(
        [math.exp(-c[d] / 0.18) / sum(math.exp(-c[e] / 0.18) for e in s["fin"]) for d in s["fin"]]),
    "noi": lambda c, s: -len(s["local"]),
    "dam": lambda c, s: None if s["c2"] is None else -abs(s["d1"] - s["d2"]),
}


@pytest.mark.parametrize("name", sorted(REFS))
def test_curve_measures_bruteforce(name):
    got = _check(name, REFS[name])
    assert np.isfinite(got).any()


def test_conventions_on_handmade_curves():
    cv = _volume()
    W = cv.shape[2]
    inp = _inputs(cost_volume=cv)
    pkr, pkrn, noi = (get_method(n)(inp) for n in ("pkr", "pkrn", "noi"))
    # one valley: no second local minimum -> c2m = the largest cost (1.1), second minimum = 0.35
    assert pkr[0, W - 1] == pytest.approx((1.1 + EPS) / (0.1 + EPS), rel=1e-5)
    assert pkrn[0, W - 1] == pytest.approx((0.35 + EPS) / (0.1 + EPS), rel=1e-5)
    assert noi[0, W - 1] == -1
    # flat curve: no strict local minimum at all, every ratio 1
    assert noi[1, W - 1] == 0 and pkrn[1, W - 1] == pytest.approx(1.0)
    # two equal minima: second minimum and second local minimum both equal c1
    assert pkr[2, W - 1] == pytest.approx(1.0) and pkrn[2, W - 1] == pytest.approx(1.0)
    # x = 0: one finite cost (d = 0): no second minimum -> NaN; MSM defined
    assert np.isnan(pkrn[:, 0]).all() and np.isfinite(get_method("msm")(inp)[:, 0]).all()


@pytest.mark.parametrize("naive", [False, True])
def test_apkr_bruteforce(naive):
    cv = _volume(seed=2)
    r = 1
    name = "apkrn" if naive else "apkr"
    got = get_method(name, radius=r)(_inputs(cost_volume=cv))
    pk = _per_pixel(cv, REFS["pkrn" if naive else "pkr"])
    H, W = pk.shape
    for y in range(H):
        for x in range(W):
            vals = [pk[yy, xx] for yy in range(max(0, y - r), min(H, y + r + 1))
                    for xx in range(max(0, x - r), min(W, x + r + 1)) if np.isfinite(pk[yy, xx])]
            assert got[y, x] == pytest.approx(sum(vals) / len(vals), rel=1e-5)


def test_lrd_bruteforce():
    cv = _volume(seed=3)
    rcv = _volume(seed=4, left=False)
    got = get_method("lrd")(_inputs(cost_volume=cv, right_cost_volume=rcv))
    D, H, W = cv.shape
    for y in range(H):
        for x in range(W):
            s = stats([float(c) for c in cv[:, y, x]])
            xr = x - s["d1"]
            if s["c2"] is None or xr < 0:
                assert np.isnan(got[y, x])
                continue
            c1r = min(float(c) for c in rcv[:, y, xr])
            want = (s["c2"] - s["c1"] + EPS) / (abs(s["c1"] - c1r) + EPS)
            assert got[y, x] == pytest.approx(want, rel=1e-5)


@pytest.mark.parametrize("name", ["uc", "acc"])
def test_uniqueness_bruteforce(name):
    cv = _volume(seed=5, W=17)
    got = get_method(name)(_inputs(cost_volume=cv))
    D, H, W = cv.shape
    for y in range(H):
        st = [stats([float(c) for c in cv[:, y, x]]) for x in range(W)]
        for x in range(W):
            r = x - st[x]["d1"]
            comp = [x2 for x2 in range(W) if x2 - st[x2]["d1"] == r]
            if name == "uc":
                best = min(st[x2]["c1"] for x2 in comp)
                winner = min(x2 for x2 in comp if st[x2]["c1"] == best)
                want = 1.0 if x == winner else 0.0
            else:
                far = max(comp, key=lambda x2: st[x2]["d1"])
                others = [st[x2]["c1"] for x2 in comp if x2 != far]
                want = 1.0 if x == far and all(st[x]["c1"] < c for c in others) else 0.0
            assert got[y, x] == want, (name, y, x)


def _images(h=6, w=16, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.integers(0, 256, (h, w, 3)).astype(np.uint8), rng.integers(0, 256, (h, w, 3)).astype(np.uint8))


def test_zsad_row_bands_equal_one_band():
    """zsad on row bands (the method runs them on threads) == one band over the image, bitwise."""
    import cv2

    from confbench.methods import cost_measures_kernels as K
    L, R = _images(h=23, w=40, seed=3)
    gl = cv2.cvtColor(L, cv2.COLOR_RGB2GRAY).astype(np.float64)
    gr = cv2.cvtColor(R, cv2.COLOR_RGB2GRAY).astype(np.float64)
    disp = np.random.default_rng(4).uniform(0, 9, gl.shape)
    disp[3, 3] = np.nan
    want = np.empty(gl.shape)
    K.zsad(gl, gr, disp, 2, 0, gl.shape[0], want)
    got = np.full(gl.shape, 5.0)
    for y0, y1 in ((0, 4), (4, 5), (5, 23)):
        K.zsad(gl, gr, disp, 2, y0, y1, got)
    assert got.tobytes() == want.tobytes()


def test_zsad_bruteforce():
    import cv2
    L, R = _images(seed=1)
    H, W = L.shape[:2]
    disp = np.random.default_rng(2).uniform(0, 5, (H, W)).astype(np.float32)
    disp[0, 3] = np.nan
    got = get_method("zsad", radius=1)(Inputs(disparity=disp, left_image=L, right_image=R))
    gl = cv2.cvtColor(L, cv2.COLOR_RGB2GRAY).astype(float)
    gr = cv2.cvtColor(R, cv2.COLOR_RGB2GRAY).astype(float)
    r = 1
    for y in range(H):
        for x in range(W):
            if not np.isfinite(disp[y, x]):
                assert np.isnan(got[y, x])
                continue
            d = int(math.floor(disp[y, x] + 0.5))
            if x - d < 0:
                assert np.isnan(got[y, x])
                continue
            cells = [(yy, xx) for yy in range(max(0, y - r), min(H, y + r + 1))
                     for xx in range(x - r, x + r + 1) if 0 <= xx < W and 0 <= xx - d < W]
            ml = np.mean([gl[c] for c in cells])
            mr = np.mean([gr[c[0], c[1] - d] for c in cells])
            want = -np.mean([abs((gl[c] - ml) - (gr[c[0], c[1] - d] - mr)) for c in cells])
            assert got[y, x] == pytest.approx(want, rel=1e-5, abs=1e-6)


def _self_curve(img, T, r):
    pos = box_volume(raw_volume(img, img, T + 1), r)
    neg = box_volume(raw_volume(img, img, T + 1, right_view=True), r)
    return pos, neg


def test_distinctiveness_family_bruteforce():
    L, R = _images(seed=3)
    H, W = L.shape[:2]
    D, T, r = 6, 3, 1
    cvol = box_volume(raw_volume(L, R, D), r).astype(np.float32)
    inp = Inputs(disparity=np.ones((H, W), np.float32), left_image=L, right_image=R, cost_volume=cvol)
    cp = {"box_radius": r}
    dts = get_method("dts", max_offset=T, cost_params=cp)(inp)
    dsm = get_method("dsm", max_offset=T, cost_params=cp)(inp)
    samm = get_method("samm", max_offset=T, cost_params=cp)(inp)
    pl, nl = _self_curve(L, T, r)
    pr, nr = _self_curve(R, T, r)
    dl = np.minimum(pl[1:].min(0), nl[1:].min(0))
    dr = np.minimum(pr[1:].min(0), nr[1:].min(0))
    np.testing.assert_allclose(dts, dl, rtol=1e-5, atol=1e-6)
    for y in range(H):
        for x in range(W):
            s = stats([float(c) for c in cvol[:, y, x]])
            d1 = s["d1"]
            want = (dl[y, x] * dr[y, x - d1] + EPS) / (s["c1"] ** 2 + EPS)
            assert dsm[y, x] == pytest.approx(want, rel=1e-4)
            a, b = [], []
            for d in range(D):
                t = d - d1
                if abs(t) > T:
                    continue
                sv = pl[t, y, x] if t >= 0 else nl[-t, y, x]
                if np.isfinite(cvol[d, y, x]) and np.isfinite(sv):
                    a.append(float(cvol[d, y, x]))
                    b.append(float(sv))
            if len(a) < 2:
                assert np.isnan(samm[y, x])
            elif np.std(a) == 0 or np.std(b) == 0:
                assert samm[y, x] == 0
            else:
                assert samm[y, x] == pytest.approx(np.corrcoef(a, b)[0, 1], rel=1e-4, abs=1e-5)


def test_registered_family_needs_and_errors():
    names = set(method_names())
    assert set(cm.COST_MEASURES) <= names
    for n in cm.COST_MEASURES:
        m = get_method(n)
        assert m.family == "cost-volume" and m.higher_is_better
    assert {"cost_volume", "right_cost_volume"} <= set(get_method("lrd").needs)
    with pytest.raises(MissingInputError):
        get_method("msm")(Inputs(disparity=np.ones((3, 4), np.float32)))
    with pytest.raises(ConfigError, match="sigma"):
        get_method("mlm", sigma=0)(_inputs(cost_volume=_volume()))
    with pytest.raises(ConfigError, match="max_offset"):
        get_method("dts", max_offset=0)(Inputs(disparity=np.ones((6, 16), np.float32), left_image=_images()[0],
                                               cost_volume=_volume(H=6, W=16)))


def test_sign_on_a_clear_case():
    """A sharp, unique minimum must score more confident than a flat curve for every measure."""
    D, H, W = 8, 1, 12
    cv = np.full((D, H, W), 1.0, np.float32)
    cv[3, 0, 10] = 0.05          # sharp minimum at x = 10
    cv[:, 0, 11] = 0.5           # flat at x = 11
    cv[2, 0, 11] = 0.45
    cv[6, 0, 11] = 0.46
    for d in range(D):
        cv[d, :, :d] = np.inf
    inp = _inputs(cost_volume=cv)
    for n in ("msm", "cur", "lc", "pkr", "pkrn", "mm", "mmn", "wmn", "wmnn", "mlm", "aml", "nem", "per", "dam"):
        c = get_method(n)(inp)
        assert c[0, 10] > c[0, 11], n
