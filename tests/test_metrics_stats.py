"""Bootstrap over frames, paired comparisons and Wilcoxon, on cases with a known answer."""
import numpy as np
import pytest

from confbench.metrics.pooling import CurveAccumulator
from confbench.metrics.protocol import get_protocol
from confbench.metrics.stats import (bootstrap_mean, bootstrap_pooled, frame_counts, paired_bootstrap,
                                     pooled_auc_weighted, wilcoxon_p)


def test_frame_counts_seeded_and_multinomial():
    a, b = frame_counts(7, 500, seed=3), frame_counts(7, 500, seed=3)
    np.testing.assert_array_equal(a, b)
    assert (a.sum(axis=1) == 7).all()
    assert not np.array_equal(a, frame_counts(7, 500, seed=4))
    # each frame is drawn once per replicate on average
    assert a.mean() == pytest.approx(1.0, abs=0.05)


def test_bootstrap_of_a_mean_has_the_closed_form_standard_error():
    """Ideal bootstrap SE of a mean of n values = sqrt(sum((x - mean)^2)) / n."""
    x = np.array([3.0, 7.5, 1.0, 12.0, 4.0, 6.5, 9.0, 2.5])
    r = bootstrap_mean(x, n_boot=40000, seed=1)
    se = np.sqrt(np.sum((x - x.mean()) ** 2)) / x.size
    assert r["est"] == pytest.approx(x.mean())
    assert r["se"] == pytest.approx(se, rel=0.02)
    assert r["lo"] < x.mean() < r["hi"]
    # 95 % percentile interval ~ mean -/+ 1.96 se for this near-symmetric case
    assert r["hi"] - r["lo"] == pytest.approx(2 * 1.96 * se, rel=0.1)
    const = bootstrap_mean([5.0] * 6, n_boot=200)
    assert const["lo"] == const["hi"] == 5.0 and const["se"] == 0.0


def _frames(rng, n=5, m=300, tied=False):
    out = []
    for _ in range(n):
        e = rng.exponential(rng.uniform(0.5, 3), m).astype(np.float32)
        c = np.zeros(m, np.float32) if tied else np.round(-e + rng.normal(0, 1, m), 1).astype(np.float32)
        out.append((e, c, None))
    return out


def test_weighted_pooled_auc_equals_rebuilding_the_curve():
    rng = np.random.default_rng(2)
    frames = _frames(rng)
    for prefix in ("trunc", "sednet", "exact"):
        p = get_protocol("default", prefix=prefix)
        for w in frame_counts(len(frames), 5, seed=9):
            acc = CurveAccumulator(p)
            for i, k in enumerate(w):
                for _ in range(k):
                    acc.add(frames[i][0], frames[i][1])
            assert pooled_auc_weighted(frames, p, w) == pytest.approx(acc.result()["auc"], abs=1e-9)


def test_pooled_bootstrap_known_answer_all_tied():
    """All confidences tied: pooled AUC = pooled mean x (1 - 1/(2 steps)) x 100; with equal-size
    frames the pooled mean is the mean of the frame means, whose bootstrap SE is known."""
    rng = np.random.default_rng(5)
    frames = _frames(rng, n=6, m=200, tied=True)
    p = get_protocol("default")
    r = bootstrap_pooled(frames, p, n_boot=20000, seed=0)
    means = np.array([f[0].astype(np.float64).mean() for f in frames])
    k = (1 - 0.5 / 20) * 100
    assert r["est"] == pytest.approx(means.mean() * k, rel=1e-9)
    assert r["se"] == pytest.approx(np.sqrt(np.sum((means - means.mean()) ** 2)) / means.size * k, rel=0.03)


def test_pooled_bootstrap_slow_path_agrees_and_is_deterministic():
    """Without ties, ``ties="sort"`` (the slow path: the pooled curve rebuilt per replicate) and the
    exact-ties fast path compute the same numbers: they must agree to rounding, replicate for
    replicate (same seed = same draws), not within some AUC points."""
    rng = np.random.default_rng(6)
    frames = []
    for _ in range(4):
        e = rng.exponential(rng.uniform(0.5, 3), 150).astype(np.float32)
        frames.append((e, (-e + rng.normal(0, 1, 150)).astype(np.float32), None))
    allc = np.concatenate([f[1] for f in frames])
    assert np.unique(allc).size == allc.size  # no ties: sort and exact define the same curve
    fast = bootstrap_pooled(frames, get_protocol("default"), n_boot=30, seed=2)
    slow = bootstrap_pooled(frames, get_protocol("default", ties="sort"), n_boot=30, seed=2)
    again = bootstrap_pooled(frames, get_protocol("default", ties="sort"), n_boot=30, seed=2)
    assert slow == again
    for k in ("est", "lo", "hi", "se"):
        assert slow[k] == pytest.approx(fast[k], rel=1e-9, abs=1e-9), k
    assert fast["lo"] < fast["est"] < fast["hi"]
    # and with ties the two rules really differ (the comparison above can fail)
    tied = [(e, np.round(c), g) for e, c, g in frames]
    assert bootstrap_pooled(tied, get_protocol("default", ties="sort"), n_boot=30, seed=2)["est"] != \
        bootstrap_pooled(tied, get_protocol("default"), n_boot=30, seed=2)["est"]


def test_paired_bootstrap_and_wilcoxon():
    rng = np.random.default_rng(8)
    a = rng.normal(50, 5, 30)
    b = a + 2.0 + rng.normal(0, 0.5, 30)      # b is clearly worse (higher AUC) on every frame
    r = paired_bootstrap(a, b, n_boot=4000, seed=0)
    assert r["est"] == pytest.approx(np.mean(a - b))
    assert r["hi"] < 0 and r["p"] < 0.01
    assert wilcoxon_p(a, b) < 1e-6
    same = paired_bootstrap(a, a.copy(), n_boot=100)
    assert same["est"] == 0 and same["p"] == 1.0
    assert np.isnan(wilcoxon_p(a, a))
    # pooled paired: a method against itself is a zero difference in every replicate
    frames = _frames(rng, n=4)
    rp = paired_bootstrap(frames, frames, protocol=get_protocol("default"), n_boot=50)
    assert rp["lo"] == rp["hi"] == 0.0


@pytest.mark.parametrize("conf, kw", [(True, {}), (True, {"ties": "sort"}), (False, {}),
                                     (False, {"optimum": "closed-form", "metric": "bad", "tau": 3.0})],
                         ids=["fast", "slow", "optimum-sorted", "optimum-closed-form"])
def test_replicates_computed_once_per_distinct_draw_are_every_replicate_bit_for_bit(conf, kw):
    """3 frames have 10 distinct draws: the 300 replicates (computed per distinct draw) equal,
    bit for bit, each replicate computed on its own (fast, slow and closed-form paths); fails if a
    draw is mapped to another's value."""
    from confbench.metrics.stats import _pooled_reps

    rng = np.random.default_rng(11)
    frames = [(e, c if conf else None, g) for e, c, g in _frames(rng, n=3, m=120)]
    p = get_protocol("default", **kw)
    counts = frame_counts(3, 300, seed=4)
    assert len(np.unique(counts, axis=0)) == 10
    _, reps = _pooled_reps(frames, p, counts)
    alone = [_pooled_reps(frames, p, w[None])[1][0] for w in counts[:len(reps)]]   # one draw: nothing to share
    assert len(reps) == len(alone) == (100 if kw.get("ties") == "sort" else 300)
    assert len(set(reps.tolist())) > 3
    assert reps.tolist() == [float(a) for a in alone]
