"""The laf preset, numpy-argsort ties, holes = zero, several criteria, statistics, baselines and
the non-finite confidence rule, each against an independent computation written here from the
scripts' descriptions (LAF-Net evaluate.py, SEDNet generate_statistic.py, AUC.py)."""
import numpy as np
import pytest

from confbench.errors import ConfigError, InputError
from confbench.metrics.pooling import CurveAccumulator, frame_result
from confbench.metrics.criteria import criteria, parse_metrics
from confbench.metrics.protocol import Protocol, get_protocol, prepare_confidence, select_pixels
from refimpl import np_trapezoid


def laf_reference(frames, theta=3.0, intervals=20):
    """evaluate.py from its description: per image GT > 0, holes read as 0 px, conf -> -conf,
    thresholds np.percentile(-conf, q) for q = 5..100, subsets -conf <= t, bad-3 rate per subset,
    np.trapz(ROC, dx=1/20) (no density-0 point); optimum b3 + (1 - b3) ln(1 - b3); means."""
    aucs, opts = [], []
    for gt, disp, conf in frames:
        d = np.where(np.isfinite(disp), disp, 0).astype(np.float32)
        v = gt > 0
        g, dd, c = gt[v], d[v], -conf[v]
        bad = np.abs(dd - g) > theta
        quants = [100.0 / intervals * t for t in range(1, intervals + 1)]
        roc = [bad[c <= np.percentile(c, q)].mean() for q in quants]
        aucs.append(np_trapezoid(roc, dx=1.0 / intervals))
        b3 = bad.mean()
        opts.append(b3 + (1 - b3) * np.log(1 - b3))
    return float(np.mean(aucs)) * 100, float(np.mean(opts)) * 100


def _frames(rng, n=3, shape=(30, 40), holes=0.1, quantise=None):
    out = []
    for _ in range(n):
        gt = rng.uniform(1, 120, shape).astype(np.float32)
        gt[rng.random(shape) < 0.2] = 0
        noise = rng.standard_t(2, shape) * rng.uniform(0.2, 4, shape)
        disp = np.abs(gt + noise).astype(np.float32) + 0.01
        disp[rng.random(shape) < holes] = np.nan
        conf = (-np.abs(noise) + rng.normal(0, 2, shape)).astype(np.float32)
        if quantise:
            conf = np.round(conf * quantise) / quantise
        out.append((gt, disp, conf))
    return out


def _acc(frames, proto):
    acc = CurveAccumulator(proto)
    for gt, disp, conf in frames:
        s = select_pixels(gt, None, disp, conf, proto)
        acc.add(s.err, s.conf, gt=s.gt)
    return acc.result()


@pytest.mark.parametrize("quantise", [None, 2])
def test_laf_preset_equals_reference(quantise):
    frames = _frames(np.random.default_rng(3), quantise=quantise)
    ref_auc, ref_opt = laf_reference(frames)
    r = _acc(frames, get_protocol("laf"))
    assert r["auc"] == pytest.approx(ref_auc, abs=1e-9)
    assert r["opt_auc"] == pytest.approx(ref_opt, abs=1e-9)


def test_laf_equals_poggi_minus_first_trapezoid():
    """AUC_laf = AUC_poggi - 0.025 * curve(5 %) on the same pixels and scale (per image)."""
    rng = np.random.default_rng(5)
    for gt, disp, conf in _frames(rng, n=4, holes=0.0):
        pl = get_protocol("laf", scale=1.0, holes="intersect")
        pp = get_protocol("poggi")
        s = select_pixels(gt, None, disp, conf, pp)
        a_laf = frame_result(s.err, s.conf, pl, gt=s.gt)
        a_pog = frame_result(s.err, s.conf, pp, gt=s.gt)
        np.testing.assert_allclose(a_laf["curve"][1:], a_pog["curve"][1:], rtol=0, atol=1e-15)
        assert a_laf["auc"] == pytest.approx(a_pog["auc"] - 0.025 * a_pog["curve"][1], abs=1e-12)


def test_holes_zero_counts_holes_as_gt_errors():
    gt = np.array([[10.0, 20.0, 0.0, 30.0]], np.float32)
    disp = np.array([[11.0, np.nan, 5.0, np.nan]], np.float32)
    s = select_pixels(gt, None, disp, None, get_protocol("default", holes="zero"))
    np.testing.assert_array_equal(s.err, [1.0, 20.0, 30.0])
    assert s.coverage == pytest.approx(1 / 3)
    s2 = select_pixels(gt, None, disp, None, get_protocol("default"))
    np.testing.assert_array_equal(s2.err, [1.0])


def sednet_argsort_reference(frames, maxdisp=192):
    """generate_statistic.py's --conf path: pooled 0 < GT < maxdisp, conf -> -conf, default
    argsort, prefixes int(linspace(0, N, 21)), np.average, trapz dx = 1/20 x 100; the map as given
    (a hole, NaN here, is the 0 px it would be in the tensor the script reads)."""
    E, C = [], []
    for gt, disp, conf in frames:
        disp = np.nan_to_num(disp, nan=0.0)
        m = (gt < maxdisp) & (gt > 0)
        E.append(np.abs(gt[m] - disp[m]))
        C.append(conf[m])
    e, c = np.concatenate(E), np.concatenate(C)
    order = (-c).argsort()
    cur = [0] + [np.average(e[order[:int(i)]].astype(np.float64)) for i in np.linspace(0, e.size, 21)[1:]]
    return np_trapezoid(cur, dx=1 / 20) * 100


def test_numpy_argsort_reproduces_the_scripts_order_on_ties():
    rng = np.random.default_rng(11)
    frames = _frames(rng, n=3, shape=(60, 80), quantise=1)     # heavy ties
    for gt, disp, conf in frames:
        gt[gt >= 192] = 0
    ref = sednet_argsort_reference(frames)
    r_np = _acc(frames, get_protocol("sednet"))                 # as shipped: the script's order
    r_ex = _acc(frames, get_protocol("sednet", ties="exact"))
    r_so = _acc(frames, get_protocol("sednet", ties="sort"))
    assert r_np["auc"] == pytest.approx(ref, abs=1e-9)
    assert r_ex["ties_at_cuts"] > 0 and r_np["ties_at_cuts"] == r_ex["ties_at_cuts"]
    # the exact curve is the mean over random tie orders: between the two deterministic orders'
    # extremes is not guaranteed, but it differs from a specific order on these ties
    assert abs(r_so["auc"] - r_ex["auc"]) > 1e-6
    # per-image path too
    gt, disp, conf = frames[0]
    p1 = get_protocol("sednet", ties="numpy-argsort", pooling="per-image")
    s = select_pixels(gt, None, disp, conf, p1)
    assert frame_result(s.err, s.conf, p1)["auc"] == pytest.approx(sednet_argsort_reference([frames[0]]), abs=1e-9)


def test_exact_ties_is_the_mean_over_tie_orders():
    rng = np.random.default_rng(2)
    e = rng.exponential(2, 400).astype(np.float32)
    c = np.round(rng.normal(0, 1, 400)).astype(np.float32)
    p = get_protocol("default", ties="numpy-argsort")
    exact = frame_result(e, c, get_protocol("default"))["auc"]
    perm_aucs = []
    for _ in range(300):
        perm = rng.permutation(400)
        perm_aucs.append(frame_result(e[perm], c[perm], p)["auc"])
    assert np.mean(perm_aucs) == pytest.approx(exact, abs=4 * np.std(perm_aucs) / np.sqrt(300))


@pytest.mark.parametrize("share", [0.0, 0.049, 0.06, 0.5, 1.0])
@pytest.mark.parametrize("name", ["poggi", "laf"])
def test_nonfinite_confidences_rank_lowest_without_nan(name, share):
    rng = np.random.default_rng(7)
    n = 1000
    e = rng.exponential(3, n).astype(np.float32)
    c = rng.normal(0, 1, n).astype(np.float32)
    k = int(round(share * n))
    idx = rng.permutation(n)[:k]
    bad = c.copy()
    bad[idx] = np.array([np.nan, np.inf, -np.inf], np.float32)[np.arange(k) % 3]
    p = get_protocol(name)
    r = frame_result(e, bad, p)
    assert np.isfinite(r["auc"]) and np.all(np.isfinite(r["curve"]))
    if k == n:      # all tied at the bottom: the random-order (constant) curve
        r0 = frame_result(e, np.zeros(n, np.float32), p)
        assert r["auc"] == pytest.approx(r0["auc"], abs=1e-12)
    else:           # same as a finite value below every finite confidence
        low = c.copy()
        low[idx] = c[np.setdiff1d(np.arange(n), idx)].min() - 1000
        assert r["auc"] == pytest.approx(frame_result(e, low, p)["auc"], abs=1e-12)
    if k == 0:
        assert r["auc"] == frame_result(e, c, p)["auc"]


def test_prepare_confidence_one_rule():
    c = prepare_confidence(np.array([np.nan, np.inf, -np.inf, -0.0, 2.0]))
    assert c.dtype == np.float32
    assert np.all(c[:3] == -np.inf) and c[3] == 0 and not np.signbit(c[3]) and c[4] == 2


def test_float64_errors_keep_precision():
    e64 = np.array([1.0, 1.0 + 1e-12, 3.0, 5.0])
    r = frame_result(e64, None, get_protocol("default"))
    assert r["mean"] == pytest.approx(np.mean(e64), rel=0, abs=1e-15)
    acc = CurveAccumulator(get_protocol("default"))
    acc.add(e64, None)
    assert acc.result()["mean"] == float(e64.sum() / 4)


def test_several_criteria_equal_separate_runs():
    frames = _frames(np.random.default_rng(9), quantise=4)
    for pool in ("pooled", "per-image"):
        multi = get_protocol("default", pooling=pool, **parse_metrics("epe,bad2,d1"))
        r = _acc(frames, multi)
        r_bad = _acc(frames, get_protocol("default", pooling=pool, metric="bad", tau=2.0))
        r_d1 = _acc(frames, get_protocol("default", pooling=pool, metric="d1"))
        r_epe = _acc(frames, get_protocol("default", pooling=pool))
        assert r["auc"] == pytest.approx(r_epe["auc"], abs=1e-12)
        assert r["auc_bad2"] == pytest.approx(r_bad["auc"], abs=1e-12)
        assert r["opt_auc_bad2"] == pytest.approx(r_bad["opt_auc"], abs=1e-12)
        assert r["auc_d1"] == pytest.approx(r_d1["auc"], abs=1e-12)
        np.testing.assert_allclose(r["d1_curve"], r_d1["curve"], atol=1e-12)
        assert "bad2_opt_curve" in r and r["ratio_bad2"] == pytest.approx(r["auc_bad2"] / r["opt_auc_bad2"])


def test_parse_metrics_and_validation():
    assert parse_metrics("epe,bad3,d1") == {"metric": "epe", "extra_metrics": ("bad3", "d1")}
    assert parse_metrics("bad0.5,epe") == {"metric": "bad", "tau": 0.5, "extra_metrics": ("epe",)}
    with pytest.raises(ConfigError, match="unknown error criterion"):
        parse_metrics("epe,bad-3")
    with pytest.raises(ConfigError, match="listed twice"):
        get_protocol("default", extra_metrics=("epe",))
    with pytest.raises(ConfigError, match="closed-form"):
        get_protocol("default", optimum="closed-form")
    with pytest.raises(ConfigError, match="per image"):
        get_protocol("laf", pooling="pooled")
    p = get_protocol("default", **parse_metrics("epe,bad3"))
    assert Protocol.from_dict(p.to_dict()) == p
    assert [c.name for c in criteria(p)] == ["epe", "bad3"]
    legacy = {**get_protocol("poggi").to_dict(), "nan_confidence": "lowest"}
    assert Protocol.from_dict(legacy) == get_protocol("poggi")
    with pytest.raises(InputError, match="gt"):
        frame_result(np.ones(4), None, get_protocol("default", metric="d1"))


def test_uncertainty_statistics_match_sednet_formulas():
    rng = np.random.default_rng(4)
    frames = []
    for _ in range(3):
        e = rng.exponential(1.5, 500).astype(np.float32)
        s = (e * rng.uniform(0.5, 1.5, 500) + rng.exponential(0.3, 500)).astype(np.float32)
        frames.append((e, -s))
    p = get_protocol("sednet", uncertainty_stats=True, max_disp=None)
    acc = CurveAccumulator(p)
    for e, c in frames:
        acc.add(e, c, gt=np.full(e.size, 50, np.float32))
    r = acc.result()
    e = np.concatenate([f[0] for f in frames]).astype(np.float64)
    s = -np.concatenate([f[1] for f in frames]).astype(np.float64)
    pear = np.sum((s - s.mean()) * (e - e.mean())) / np.sqrt(np.sum((s - s.mean()) ** 2) * np.sum((e - e.mean()) ** 2))
    assert r["pearson"] == pytest.approx(pear, abs=1e-12)
    assert r["abs_epe_minus_s_mean"] == pytest.approx(np.mean(np.abs(e - s)), abs=1e-12)
    assert r["abs_epe_minus_s_std"] == pytest.approx(np.std(np.abs(e - s)), abs=1e-12)
    assert r["inlier_share_soft"] == pytest.approx(np.mean(np.abs(e - e.mean()) < 3 * e.std()))
    assert r["inlier_share_hard"] == pytest.approx(np.mean(e < 3))


def test_baselines_random_and_both_optima():
    rng = np.random.default_rng(8)
    e = rng.exponential(3, 2000).astype(np.float32)
    c = rng.normal(size=2000).astype(np.float32)
    p = get_protocol("default", metric="bad", tau=3.0, baselines=True)
    r = frame_result(e, c, p)
    m = np.mean(e > 3)
    assert r["random_auc"] == pytest.approx(m * (1 - 0.5 / 20) * 100, abs=1e-12)
    assert r["random_auc"] == pytest.approx(frame_result(e, np.zeros_like(c), p)["auc"], abs=1e-12)
    assert r["opt_auc_closed"] == pytest.approx((m + (1 - m) * np.log(1 - m)) * 100, abs=1e-12)
    assert r["opt_auc_sorted"] == r["opt_auc"]
    # the sorted (discrete) optimum is above the continuous closed form
    assert r["opt_auc_sorted"] >= r["opt_auc_closed"]
