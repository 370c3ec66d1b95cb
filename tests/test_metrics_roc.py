"""ROC curves, ties, AUC and closed forms against brute-force computations."""
import itertools
import math

import numpy as np
import pytest

from confbench.errors import InputError
from confbench.metrics.roc import (auc, auc_ratio, density_grid, optimal_bad_auc_closed_form,
                                   optimal_curve, percentile_auc, percentile_curve, prefix_lengths,
                                   prefix_sums, roc_curve)

from refimpl import np_trapezoid

GRID = density_grid(20)


def _lengths(n, dens, prefix):
    if prefix == "trunc":
        return [math.floor(d * n) for d in dens]
    if prefix == "sednet":
        return [int(x) for x in np.linspace(0, n, len(dens))]
    return [d * n for d in dens]


def naive_sort_curve(err, conf, dens=GRID, prefix="trunc"):
    """Python's sorted() is stable: ties stay in input order."""
    order = sorted(range(len(conf)), key=lambda i: -float(conf[i]))
    e = [float(err[i]) for i in order]
    out = []
    for d, k in zip(dens, _lengths(len(e), dens, prefix)):
        if d == 0:
            out.append(0.0)
        elif k == 0:
            out.append(e[0])
        else:
            m = int(math.floor(k))
            s = sum(e[:m]) + (k - m) * (e[m] if m < len(e) else 0.0)
            out.append(s / k)
    return np.array(out)


def _data(rng, n, levels=None):
    err = rng.exponential(2.0, n).astype(np.float32)
    conf = (rng.integers(0, levels, n) if levels else rng.random(n)).astype(np.float32)
    return err, conf


def test_density_grid():
    g = density_grid(20)
    assert g.size == 21 and g[0] == 0 and g[-1] == 1
    np.testing.assert_allclose(np.diff(g), 0.05)
    with pytest.raises(InputError):
        density_grid(0)


@pytest.mark.parametrize("prefix", ["trunc", "exact", "sednet"])
@pytest.mark.parametrize("levels", [None, 3, 121, 1])
def test_sort_mode_equals_naive_loop(prefix, levels):
    rng = np.random.default_rng(levels or 7)
    for n in (1, 5, 19, 20, 164, 777):
        err, conf = _data(rng, n, levels)
        got = roc_curve(err, conf, GRID, ties="sort", prefix=prefix)
        np.testing.assert_allclose(got, naive_sort_curve(err, conf, GRID, prefix), rtol=1e-12, atol=1e-12)


def test_no_ties_exact_equals_sort():
    rng = np.random.default_rng(1)
    err, conf = _data(rng, 5000)
    assert np.unique(conf).size == conf.size
    np.testing.assert_array_equal(roc_curve(err, conf, ties="exact"), roc_curve(err, conf, ties="sort"))


@pytest.mark.parametrize("prefix", ["trunc", "exact"])
def test_exact_ties_equal_enumeration_of_all_orders(prefix):
    """The expected curve equals the mean over ALL n! input orders of the stable-sort curve."""
    rng = np.random.default_rng(2)
    dens = np.array([0, 0.1, 0.2, 0.35, 0.5, 0.6, 0.8, 0.9, 1.0])
    for conf in (np.array([1, 1, 2, 2, 2, 0, 1], np.float32), np.zeros(6, np.float32),
                 np.array([3, -np.inf, -np.inf, 3, 0, 5, 3], np.float32)):
        err = rng.exponential(1.0, conf.size)
        perms = list(itertools.permutations(range(conf.size)))
        mean = np.mean([naive_sort_curve(err[list(p)], conf[list(p)], dens, prefix) for p in perms], axis=0)
        np.testing.assert_allclose(roc_curve(err, conf, dens, ties="exact", prefix=prefix), mean,
                                   rtol=1e-12, atol=1e-12)


def test_exact_ties_equal_average_of_random_tie_breaks():
    """Monte-Carlo check on a bigger array with heavy ties.

    Each random tie-breaking gives a curve; their mean converges to the exact
    curve with standard error s/sqrt(R). We allow 5 standard errors per point
    (probability of a false failure < 1e-5 per point, for 21 points)."""
    rng = np.random.default_rng(3)
    err, conf = _data(rng, 3000, levels=7)
    R = 400
    curves = np.array([roc_curve(err[p], conf[p], ties="sort") for p in
                       (rng.permutation(err.size) for _ in range(R))])
    mean, se = curves.mean(0), curves.std(0, ddof=1) / np.sqrt(R)
    exact = roc_curve(err, conf, ties="exact")
    assert (np.abs(exact - mean) <= 5 * se + 1e-12).all()
    assert se[1:-1].max() > 1e-3        # ties really change the sort-mode curve
    # constant confidence: every prefix's expected mean is the overall mean
    flat = roc_curve(err, np.zeros_like(conf), ties="exact")
    np.testing.assert_allclose(flat[1:], err.astype(np.float64).mean(), rtol=1e-12)


def test_multi_channel_and_prefix_sums():
    rng = np.random.default_rng(4)
    err, conf = _data(rng, 500, levels=9)
    two = np.stack([err, (err > 3).astype(np.float32)])
    c2 = roc_curve(two, conf, ties="exact")
    np.testing.assert_array_equal(c2[0], roc_curve(err, conf, ties="exact"))
    np.testing.assert_array_equal(c2[1], roc_curve(two[1], conf, ties="exact"))
    order = np.argsort(-conf, kind="stable")
    cs = np.concatenate([[0], np.cumsum(err[order].astype(np.float64))])
    ks = np.array([0, 1, 17, 250, 499, 500])
    np.testing.assert_allclose(prefix_sums(err, conf, ks, "sort")[0], cs[ks], rtol=1e-12)


def test_optimal_curve():
    rng = np.random.default_rng(5)
    err = np.round(rng.exponential(1.0, 1001), 1).astype(np.float32)   # many equal errors
    s = np.sort(err.astype(np.float64))
    ks = [math.floor(d * err.size) for d in GRID]
    ref = [0.0] + [s[:k].mean() for k in ks[1:]]
    opt = optimal_curve(err)
    np.testing.assert_allclose(opt, ref, rtol=1e-12)
    conf = rng.random(err.size).astype(np.float32)
    assert (opt <= roc_curve(err, conf) + 1e-12).all()   # no order beats the oracle
    assert opt[-1] == pytest.approx(err.mean(dtype=np.float64))


def test_small_n_never_nan():
    err = np.array([4.0, 1.0, 2.0])
    conf = np.array([0.1, 0.9, 0.5])
    c = roc_curve(err, conf)
    assert np.isfinite(c).all() and c[0] == 0
    assert c[1] == 1.0          # floor(0.05*3) = 0 pixels: the most confident pixel's error
    assert c[-1] == pytest.approx(7 / 3)


def test_prefix_rules():
    # SEDNet's linspace truncation is one pixel shorter for N = 164 at some densities
    n = 164
    tr, sd = prefix_lengths(n, GRID, "trunc"), prefix_lengths(n, GRID, "sednet")
    np.testing.assert_array_equal(tr, (np.arange(21) * n) // 20)
    np.testing.assert_array_equal(sd, np.linspace(0, n, 21).astype(int))
    assert (tr - sd).max() == 1
    with pytest.raises(InputError):
        prefix_lengths(10, [0, 0.3, 1], "sednet")


def test_auc_and_ratio():
    y = np.array([0, 1.0, 3.0, 2.0, 2.0])
    assert auc(y, density_grid(4)) == pytest.approx(0.25 * (0 / 2 + 1 + 3 + 2 + 2 / 2))
    d = np.array([0, 0.1, 0.5, 0.7, 1.0])
    ref = sum((d[i + 1] - d[i]) * (y[i] + y[i + 1]) / 2 for i in range(4))
    assert auc(y, d) == pytest.approx(ref)
    assert auc_ratio(2.0, 1.0) == 2.0 and auc_ratio(0.0, 0.0) == 1.0 and auc_ratio(1.0, 0.0) == np.inf


@pytest.mark.parametrize("eps", [0.0, 0.02, 0.137, 0.5, 1.0])
def test_closed_form_bad_optimal_converges(eps):
    """Sorted (oracle) bad-curve AUC on a fine grid approaches eps + (1-eps) ln(1-eps)."""
    cf = optimal_bad_auc_closed_form(eps)
    diffs = []
    for n in (100, 1000, 20000):
        ind = np.zeros(n, np.float32)
        ind[: int(round(eps * n))] = 1
        dens = density_grid(n)            # one step per pixel
        diffs.append(abs(auc(optimal_curve(ind, dens), dens) - cf))
    assert diffs[-1] < 2e-3
    assert diffs[-1] <= diffs[0] + 1e-12
    if eps == 0:
        assert cf == 0
    if eps == 1:
        assert cf == 1


def _auc_py_reference(err_ind, conf, intervals=20):
    """protocols.md, AUC.py arithmetic: [rate at 100 %] + 19 subset rates + [0]; trapz dx = 1/20."""
    quants = [100.0 / intervals * t for t in range(1, intervals)]
    thresholds = [np.percentile(conf, q) for q in quants]
    pts = [err_ind[conf >= t].mean() for t in thresholds]
    roc = [err_ind.mean()] + pts + [0]
    return roc, np_trapezoid(roc, dx=1.0 / intervals)


@pytest.mark.parametrize("levels", [None, 4, 1])
def test_percentile_curve_matches_auc_py(levels):
    rng = np.random.default_rng(11)
    err, conf = _data(rng, 2345, levels)
    ind = err > 3
    curve = percentile_curve(ind.astype(np.float32), conf)
    roc, ref_auc = _auc_py_reference(ind, conf)
    np.testing.assert_array_equal(curve[::-1], roc)
    assert percentile_auc(curve) == ref_auc
    # optimal: -|error| as the confidence
    opt = percentile_curve(ind.astype(np.float32), -err)
    assert percentile_auc(opt) == _auc_py_reference(ind, -err)[1]


def test_input_errors():
    with pytest.raises(InputError, match="NaN"):
        roc_curve(np.ones(3), np.array([0.1, np.nan, 0.3]))
    with pytest.raises(InputError, match="empty"):
        roc_curve(np.ones(0), np.ones(0))
    with pytest.raises(InputError, match="length"):
        roc_curve(np.ones(3), np.ones(4))
    with pytest.raises(InputError, match="ties"):
        roc_curve(np.ones(3), np.ones(3), ties="random")
    with pytest.raises(InputError):
        optimal_bad_auc_closed_form(1.5)
