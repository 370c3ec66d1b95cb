"""Protocol records, presets, and the two reference scripts' arithmetic re-implemented here.

The references below are written from docs/protocols.md (not from confbench's
code): SEDNet's generate_statistic.py and Poggi's AUC.py. Inputs have no
confidence ties where the reference's order would be arbitrary (SEDNet's
unstable argsort); the percentile rule is deterministic, so ties are kept there.
"""
import json

import numpy as np
import pytest

from confbench.errors import ConfigError, InputError, MissingInputError, UnknownNameError
from confbench.metrics.pooling import CurveAccumulator
from confbench.metrics.protocol import PRESETS, Protocol, get_protocol, select_pixels, valid_pixels

from refimpl import np_trapezoid


# ---------------------------------------------------------------- references
def sednet_reference(frames, maxdisp=192):
    """Pooled: concat pixels with 0 < GT < maxdisp; argsort by uncertainty (= -conf);
    prefixes int(linspace(0, N, 21)); mean EPE; trapz dx=1/20 x 100; D1 closed form."""
    E, C, G = [], [], []
    for gt, disp, conf in frames:
        m = (gt < maxdisp) & (gt > 0)
        E.append(np.abs(gt[m] - disp[m]))          # float32, like SEDNet's tensors
        C.append(conf[m])
        G.append(gt[m])
    e, c, g = (np.concatenate(x) for x in (E, C, G))
    e64 = e.astype(np.float64)
    d1 = ((e > 3) & (e > 0.05 * g)).astype(np.float64)
    index = np.linspace(0, e.size, 21)
    order_opt, order = e.argsort(), (-c).argsort()
    opt, cur, d1c = [0], [0], [0]
    for idx in index[1:]:
        idx = int(idx)
        opt.append(e64[order_opt[:idx]].mean())
        cur.append(e64[order[:idx]].mean())
        d1c.append(d1[order[:idx]].mean())
    b = d1.mean()
    return {"auc": np_trapezoid(cur, dx=1 / 20) * 100, "opt_auc": np_trapezoid(opt, dx=1 / 20) * 100,
            "auc_d1": np_trapezoid(d1c, dx=1 / 20) * 100, "opt_auc_d1": (b + (1 - b) * np.log(1 - b)) * 100,
            "curve": cur, "n": e.size}


def poggi_reference(frames, tau=3.0, intervals=20):
    """Per image: GT > 0; bad = |d - GT| > tau; percentile thresholds q = 5..95, subsets conf >= t;
    ROC = [rate] + points + [0]; trapz dx = 1/20; optimal with -|d - GT|; mean of per-image AUCs."""
    aucs, opts = [], []
    quants = [100.0 / intervals * t for t in range(1, intervals)]
    for gt, disp, conf in frames:
        v = gt > 0
        g, d, c = gt[v], disp[v], conf[v]
        badm = np.abs(d - g) > tau
        gconf = -np.abs(d - g)
        roc = [badm.mean()] + [badm[c >= np.percentile(c, q)].mean() for q in quants] + [0]
        opt = [badm.mean()] + [badm[gconf >= np.percentile(gconf, q)].mean() for q in quants] + [0]
        aucs.append(np_trapezoid(roc, dx=1.0 / intervals))
        opts.append(np_trapezoid(opt, dx=1.0 / intervals))
    return float(np.mean(aucs)), float(np.mean(opts))


def _frames(rng, counts, shape=(24, 30), quantise=None, outside=True):
    """Frames whose numbers of pixels with 0 < GT < 192 are exactly ``counts``."""
    out = []
    for k in counts:
        gt = rng.uniform(1, 180, shape).astype(np.float32)
        drop = rng.permutation(gt.size)[: gt.size - k]
        bad_vals = np.array([0, np.nan, 192, 250] if outside else [0], np.float32)
        gt.flat[drop] = bad_vals[rng.integers(0, bad_vals.size, drop.size)]
        noise = rng.standard_t(2, shape) * rng.uniform(0.2, 3, shape)
        disp = np.abs(np.nan_to_num(gt, nan=50) + noise).astype(np.float32) + 0.01
        conf = (-np.abs(noise) + rng.normal(0, 1.5, shape)).astype(np.float32)
        if quantise:
            conf = np.round(conf * quantise) / quantise
        out.append((gt, disp, conf))
    return out


def _run(frames, proto, **kw):
    acc = CurveAccumulator(proto, **kw)
    for gt, disp, conf in frames:
        sel = select_pixels(gt, {}, disp, conf, proto)
        acc.add(sel.err, sel.conf, gt=sel.gt)
    r = acc.result()
    acc.close()
    return r


# ---------------------------------------------------------------- presets vs references
@pytest.mark.parametrize("counts", [(600, 400, 292), (720, 719, 1)])   # N = 1292 is a linspace edge case
def test_sednet_preset_matches_reference(counts):
    rng = np.random.default_rng(sum(counts))
    frames = _frames(rng, counts)
    ref = sednet_reference(frames)
    allc = np.concatenate([c[(g > 0) & (g < 192)] for g, _, c in frames])
    assert np.unique(allc).size == allc.size == ref["n"]          # no ties: the reference order is defined
    for budget in (10 ** 9, 4000):                                 # in memory, and spilled
        r = _run(frames, get_protocol("sednet"), memory_budget=budget)
        assert r["n_pixels"] == ref["n"]
        for k in ("auc", "opt_auc", "auc_d1", "opt_auc_d1"):
            assert r[k] == pytest.approx(ref[k], rel=1e-9, abs=1e-12), k
        np.testing.assert_allclose(r["curve"], ref["curve"], rtol=1e-9)


def test_sednet_prefix_rule_matters_at_edge():
    """At N = 1292 SEDNet's linspace prefix differs from floor(δN); only "sednet" reproduces it."""
    frames = _frames(np.random.default_rng(5), (600, 400, 292))
    ref = sednet_reference(frames)
    trunc = _run(frames, get_protocol("sednet", prefix="trunc"))
    assert not np.allclose(trunc["curve"], ref["curve"], rtol=1e-12, atol=0)
    assert trunc["auc"] == pytest.approx(ref["auc"], rel=1e-3)     # ...but only by one pixel


@pytest.mark.parametrize("quantise", [None, 2])
def test_poggi_preset_matches_reference(quantise):
    rng = np.random.default_rng(9)
    frames = _frames(rng, (500, 37, 700, 301), quantise=quantise, outside=False)
    ref_auc, ref_opt = poggi_reference(frames)
    r = _run(frames, get_protocol("poggi"))
    assert r["n_frames"] == 4 and r["pooling"] == "per-image"
    assert r["auc"] == pytest.approx(ref_auc, rel=1e-9)
    assert r["opt_auc"] == pytest.approx(ref_opt, rel=1e-9)
    assert 0 < r["opt_auc"] < r["auc"] < 1                          # a fraction, not x 100


def test_default_preset_is_pooled_exact_epe():
    p = get_protocol("default")
    assert (p.metric, p.pooling, p.ties, p.density_steps, p.mask, p.holes, p.scale) == \
        ("epe", "pooled", "exact", 20, "all", "intersect", 100.0)
    frames = _frames(np.random.default_rng(2), (300, 200), quantise=1)   # heavy ties
    r = _run(frames, p)
    E = np.concatenate([np.abs(g - d)[(g > 0) & np.isfinite(g)] for g, d, _ in frames])
    assert r["mean"] == pytest.approx(E.astype(np.float64).mean(), rel=1e-6)
    assert r["opt_auc"] < r["auc"]


# ---------------------------------------------------------------- the record itself
def test_get_protocol_and_serialisation():
    assert set(PRESETS) == {"default", "sednet", "poggi", "laf"}
    p = get_protocol("sednet", ties="sort")
    assert p.ties == "sort" and p.max_disp == 192 and PRESETS["sednet"].ties == "numpy-argsort"
    d = json.loads(json.dumps(p.to_dict()))
    assert Protocol.from_dict(d) == p
    assert get_protocol(d) == p
    assert get_protocol({"base": "poggi", "tau": 1.0}).tau == 1.0
    with pytest.raises(UnknownNameError, match="did you mean 'sednet'"):
        get_protocol("sedent")
    with pytest.raises(ConfigError, match="ties"):
        get_protocol("default", ties="random")
    with pytest.raises(ConfigError, match="unknown protocol field"):
        get_protocol("default", colour="red")
    with pytest.raises(ConfigError, match="per image"):
        get_protocol("poggi", pooling="pooled")
    with pytest.raises(ConfigError, match="max_disp"):
        Protocol(min_disp=5, max_disp=2)


def test_describe_states_conventions():
    for name, must in {"default": ["pooled", "expected value", "x 100", "coverage"],
                       "sednet": ["GT < 192", "linspace", "numpy's default np.argsort", "D1", "read as disparity 0"],
                       "laf": ["per image", "-confidence <=", "1/20 ... 1 only", "closed form", "read as disparity 0"],
                       "poggi": ["per image", "percentile", "bad-3", "fraction", "-|error|"]}.items():
        text = get_protocol(name).describe()
        assert "\n" not in text
        for word in must:
            assert word in text, (name, word)


# ---------------------------------------------------------------- pixel rules
def test_valid_pixels_and_selection():
    n = np.nan
    gt = np.array([[0, 5, 10, 200], [n, 1, 2, 3]], np.float32)
    disp = np.array([[1, n, 11, 190], [1, 1, n, 4]], np.float32)
    noc = np.array([[1, 1, 1, 1], [1, 0, 1, 1]], bool)
    p = get_protocol("default", max_disp=192)
    np.testing.assert_array_equal(valid_pixels(gt, {}, disp, p),
                                  [[0, 0, 1, 0], [0, 1, 0, 1]])
    pn = get_protocol("default", mask="noc", min_disp=1.5)
    np.testing.assert_array_equal(valid_pixels(gt, {"noc": noc}, disp, pn),
                                  [[0, 0, 1, 1], [0, 0, 0, 1]])
    np.testing.assert_array_equal(valid_pixels(gt, {"noc": noc}, None, pn), [[0, 1, 1, 1], [0, 0, 1, 1]])
    with pytest.raises(MissingInputError, match="noc"):
        valid_pixels(gt, {}, disp, pn)
    # holes: fill evaluates every GT pixel of rows with some valid input
    pf = get_protocol("default", holes="fill")
    sel = select_pixels(gt, {}, disp, None, pf)
    np.testing.assert_array_equal(sel.valid, [[0, 1, 1, 1], [0, 1, 1, 1]])
    # row 0: the hole at x=1 lies between 1 and 11 -> 1; row 1: hole at x=2 between 1 and 4 -> 1
    np.testing.assert_allclose(sel.err, [4, 1, 10, 0, 1, 1])
    si = select_pixels(gt, {}, disp, np.arange(8, dtype=np.float32).reshape(2, 4), p)
    assert si.n_gt == 5 and si.coverage == pytest.approx(3 / 5)
    np.testing.assert_array_equal(si.conf, [2, 5, 7])
    conf = np.full(gt.shape, np.nan, np.float32)
    assert (select_pixels(gt, {}, disp, conf, p).conf == -np.inf).all()
    with pytest.raises(InputError, match="shape"):
        select_pixels(gt, {}, disp[:, :3], None, p)
