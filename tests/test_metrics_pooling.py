"""Aggregation over frames: streaming pooled == concatenated, spill path, per-image means, skips."""
import zlib

import numpy as np
import pytest

from confbench.errors import InputError
from confbench.metrics.pooling import CurveAccumulator, frame_result
from confbench.metrics.selection import _f32_keys, _keys_to_f32
from confbench.metrics.protocol import get_protocol
from confbench.metrics.roc import auc, density_grid, optimal_curve, roc_curve


def _frames(rng, sizes, kind="levels"):
    out = []
    for n in sizes:
        err = (rng.exponential(1.5, n) * (rng.random(n) < 0.9)).astype(np.float32)  # 10 % exact zeros
        if kind == "levels":
            conf = rng.integers(0, 13, n).astype(np.float32)
        elif kind == "wild":   # negatives, -inf, signed zeros, adjacent float32 values (same radix bin)
            pool = np.array([-np.inf, -0.0, 0.0, -3.5, 1e-30, -1e-30, 7e30], np.float32)
            adj = np.float32(1.0) + np.arange(5, dtype=np.float32) * np.float32(2 ** -23)
            conf = np.concatenate([pool, adj])[rng.integers(0, 12, n)]
        elif kind == "constant":
            conf = np.full(n, 0.25, np.float32)
        else:
            conf = rng.standard_normal(n).astype(np.float32)
        gt = rng.uniform(1, 100, n).astype(np.float32)
        out.append((err, conf, gt))
    return out


def _concat(frames):
    return [np.concatenate([f[i] for f in frames]) for i in range(3)]


def test_radix_keys_preserve_order():
    v = np.array([-np.inf, -7e30, -1.5, -1e-38, 0.0, 1e-45, 1e-38, 1.0, np.nextafter(np.float32(1), np.float32(2)), 3e38, np.inf],
                 np.float32)
    k = _f32_keys(v)
    assert (np.diff(k.astype(np.int64)) > 0).all()
    np.testing.assert_array_equal(_keys_to_f32(k), v)


@pytest.mark.parametrize("kind", ["levels", "wild", "constant", "continuous"])
@pytest.mark.parametrize("ties", ["exact", "sort"])
@pytest.mark.parametrize("prefix", ["trunc", "exact", "sednet"])
def test_streaming_pooled_equals_concatenated(kind, ties, prefix):
    rng = np.random.default_rng(zlib.crc32(f"{kind}{ties}{prefix}".encode()))
    frames = _frames(rng, [0, 1, 700, 13, 1500, 0, 999], kind)
    p = get_protocol("sednet", ties=ties, prefix=prefix, max_disp=None)
    E, C, G = _concat(frames)
    ref = frame_result(E, C, p, gt=G)
    for budget in (10 ** 9, 3000):       # all in memory; nearly all spilled
        acc = CurveAccumulator(p, memory_budget=budget)
        for e, c, g in frames:
            acc.add(e, c, gt=g)
        r = acc.result()
        assert (acc.n_spilled > 0) == (budget == 3000)
        assert r["n_frames"] == 5 and r["n_skipped"] == 2 and r["n_pixels"] == E.size
        for k in ("curve", "opt_curve", "d1_curve"):
            np.testing.assert_array_equal(r[k], ref[k])   # bit-for-bit
        for k in ("auc", "opt_auc", "ratio", "auc_d1", "opt_auc_d1"):
            assert r[k] == ref[k], k
        # and the in-memory reference itself against a plain stable argsort (sort mode)
        if ties == "sort" and prefix == "trunc":
            order = np.argsort(-C, kind="stable")
            cs = np.concatenate([[0], np.cumsum(E[order].astype(np.float64))])
            ks = np.floor(density_grid(20) * E.size).astype(int)
            np.testing.assert_allclose(r["curve"][1:], cs[ks[1:]] / ks[1:], rtol=1e-11)
        acc.close()


def test_spill_files_are_written_and_removed(tmp_path):
    rng = np.random.default_rng(0)
    acc = CurveAccumulator("default", memory_budget=1, tmpdir=tmp_path)
    for e, c, _ in _frames(rng, [300, 400, 500]):
        acc.add(e, c)
    spilled = [p for p in tmp_path.rglob("*.npy")]
    assert acc.n_spilled == 3 and len(spilled) == 6        # conf + values per frame
    r = acc.result()
    acc.close()
    assert not any(tmp_path.iterdir())
    assert np.isfinite(r["curve"]).all()


def test_bounded_memory_many_frames():
    """Memory in use stays under the budget however many frames are added."""
    rng = np.random.default_rng(1)
    acc = CurveAccumulator("default", memory_budget=50_000)
    frames = _frames(rng, [2000] * 30, "continuous")
    for e, c, _ in frames:
        acc.add(e, c)
        assert acc._mem_bytes <= 50_000
    E, C, _ = _concat(frames)
    np.testing.assert_array_equal(acc.result()["curve"], roc_curve(E, C))
    acc.close()


def test_optimal_only_accumulator():
    rng = np.random.default_rng(2)
    frames = _frames(rng, [100, 0, 250])
    acc = CurveAccumulator("default", memory_budget=2000)
    for e, _, _ in frames:
        acc.add(e, None)
    r = acc.result()
    E = _concat(frames)[0]
    np.testing.assert_array_equal(r["curve"], optimal_curve(E))
    assert r["auc"] == r["opt_auc"] == auc(optimal_curve(E)) * 100 and r["ratio"] == 1.0
    with pytest.raises(InputError, match="every frame"):
        acc.add(E[:5], np.ones(5, np.float32))


def test_per_image_means():
    rng = np.random.default_rng(3)
    frames = _frames(rng, [400, 0, 50, 900], "continuous")
    for name in ("poggi", "default"):
        p = get_protocol(name, pooling="per-image")
        acc = CurveAccumulator(p)
        rows = []
        for e, c, g in frames:
            acc.add(e, c, gt=g)
            rows.append(frame_result(e, c, p, gt=g))
        r = acc.result()
        used = [x for x in rows if not x["skipped"]]
        assert r["n_frames"] == 3 and r["n_skipped"] == 1 and len(used) == 3
        assert r["auc"] == pytest.approx(np.mean([x["auc"] for x in used]), rel=1e-14)
        assert r["opt_auc"] == pytest.approx(np.mean([x["opt_auc"] for x in used]), rel=1e-14)
        np.testing.assert_allclose(r["curve"], np.mean([x["curve"] for x in used], axis=0), rtol=1e-14)
        assert r["curve"].size == p.density_steps + 1


def test_empty_never_nan():
    p = get_protocol("default")
    fr = frame_result(np.zeros(0, np.float32), np.zeros(0, np.float32), p)
    assert fr["skipped"] and fr["n"] == 0 and fr["auc"] is None
    acc = CurveAccumulator(p)
    acc.add(np.zeros(0), np.zeros(0))
    r = acc.result()
    assert r["n_skipped"] == 1 and r["n_frames"] == 0 and r["auc"] is None and r["curve"] is None


def test_nan_confidence_is_lowest_and_bad_metric():
    err = np.array([0.5, 9.0, 1.0, 4.0], np.float32)
    conf = np.array([0.9, np.nan, 0.5, 0.1], np.float32)
    p = get_protocol("default", metric="bad", tau=3.0, scale=1.0, density_steps=4)
    r = frame_result(err, conf, p)
    # bad indicator [0, 1, 0, 1]; order 0.9, 0.5, 0.1, NaN(-inf) -> prefix rates 0, 0, 1/3, 1/2
    np.testing.assert_allclose(r["curve"], [0, 0, 0, 1 / 3, 0.5])
    np.testing.assert_allclose(r["opt_curve"], [0, 0, 0, 1 / 3, 0.5])
    assert r["ratio"] == 1.0 and r["mean"] == 0.5


def test_input_checks():
    acc = CurveAccumulator("default")
    with pytest.raises(InputError, match="pixels"):
        acc.add(np.ones(3), np.ones(4))
    with pytest.raises(InputError, match="finite"):
        acc.add(np.array([1.0, np.inf]), np.ones(2))
    sd = CurveAccumulator("sednet")
    sd.add(np.ones(3), np.ones(3), gt=np.ones(3))
    with pytest.raises(InputError, match="gt"):
        sd.add(np.ones(3), np.ones(3))
