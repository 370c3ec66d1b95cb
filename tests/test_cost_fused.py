"""The fused cost-curve pass (confbench.methods.cost_fused) against the per-measure reference
kernels (confbench.methods.cost_measures_kernels): bitwise for every statistic but the
exponential sums, which are bounded (exp terms within 4 ulp; relative 2e-6 on the sums)."""
import numpy as np
import pytest

from confbench.frame import Inputs
from confbench.methods import cost_fused as F
from confbench.methods import cost_fused_kernels as FK
from confbench.methods import cost_measures_kernels as K
from confbench.methods import get_method
from confbench.methods.cost_measures import COST_MEASURES

EXPS = ((0, F.exp_scale(0, 0.3)), (1, F.exp_scale(1, 0.2)), (2, F.exp_scale(2, 0.1)), (3, F.exp_scale(3, 0.18)),
        (0, F.exp_scale(0, 0.01)))


def _volume(kind, D=37, H=9, W=61, seed=0):
    rng = np.random.default_rng(seed)
    if kind == "quantised":  # ties and plateaus
        v = (rng.integers(0, 6, (D, H, W)) / 4).astype(np.float32)
    elif kind == "smooth":  # real-ish: a few valleys per curve
        d = np.arange(D, dtype=np.float32)[:, None, None]
        c = rng.uniform(0, D, (1, H, W)).astype(np.float32)
        v = (0.02 * np.abs(d - c) + 0.3 * np.sin(d / rng.uniform(1, 5, (1, H, W)))
             + 0.05 * rng.random((D, H, W))).astype(np.float32) + 0.5
    else:
        v = (rng.random((D, H, W)) * 2).astype(np.float32)
    for d in range(D):
        v[d, :, :d] = np.inf
    v[rng.random(v.shape) < 0.03] = np.nan
    v[:, 1, 7] = np.inf          # a curve with no finite cost
    v[:, 2, 9] = 0.75            # a flat curve
    v[5:, 3, 11] = np.nan        # NaN tail
    return np.ascontiguousarray(v)


def _reference(cv):
    D, H, W = cv.shape
    f = lambda: np.empty((H, W), np.float32)  # noqa: E731
    i = lambda: np.empty((H, W), np.int32)  # noqa: E731
    r = dict(c1=f(), d1=i(), c2=f(), d2=i(), c2m=f(), d2m=i(), csum=f(), cmax=f(), nfinite=i(), nlocal=i())
    K.curve_stats(cv, 0, H, True, r["c1"], r["d1"], r["c2"], r["d2"], r["c2m"], r["d2m"], r["csum"], r["cmax"],
                  r["nfinite"], r["nlocal"])
    r["lo"], r["hi"] = f(), f()
    K.neighbours(cv, r["d1"], 0, H, r["lo"], r["hi"])
    for m, s in EXPS:
        o = np.empty((H, W), np.float64)
        K.exp_sums(cv, r["c1"], r["d1"], m, s, 0, H, o)
        r[F.exp_key(m, s)] = o
    return r


@pytest.mark.parametrize("kind", ["quantised", "smooth", "uniform"])
@pytest.mark.parametrize("nthreads", [1, 2])
def test_fused_equals_reference(kind, nthreads):
    cv = _volume(kind)
    ref = _reference(cv)
    st = F.statistics(cv, dict(local=True, nb=True, exps=EXPS, rmin=True), rcv=cv, nthreads=nthreads)
    for k in ("c1", "d1", "c2", "d2", "c2m", "d2m", "csum", "cmax", "nfinite", "nlocal", "lo", "hi"):
        assert st[k].tobytes() == ref[k].tobytes(), k
    for m, s in EXPS:
        a, b = st[F.exp_key(m, s)], ref[F.exp_key(m, s)]
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        ok = ~np.isnan(b)
        np.testing.assert_allclose(a[ok], b[ok], rtol=2e-6, atol=1e-6 if m == 3 else 1e-30, err_msg=f"mode {m}")
    # LRD's right minimum: bitwise the reference's min at the match
    want = np.empty(cv.shape[1:], np.float32)
    K.right_min_at_match(cv, ref["d1"], want)
    from confbench.methods.cost_measures import _at_match
    np.testing.assert_array_equal(_at_match(st["rmin"], ref["d1"]), want)


def test_shared_exp_terms_equal_separate():
    """MLM/NEM and AML/PER pairs at the same scale (terms computed once) == each alone, bitwise."""
    cv = _volume("smooth", seed=7)
    pairs = ((0, 5.0), (3, 5.0), (1, 9.0), (2, 9.0), (3, 2.0))
    both = F.statistics(cv, dict(local=False, nb=False, exps=pairs, rmin=False), nthreads=1)
    assert list(F._partners(np.array([m for m, _ in pairs]), np.array([s for _, s in pairs], np.float32))) == \
        [1, -2, 3, -2, -1]
    for e in pairs:
        alone = F.statistics(cv, dict(local=False, nb=False, exps=(e,), rmin=False), nthreads=1)
        assert alone[F.exp_key(*e)].tobytes() == both[F.exp_key(*e)].tobytes(), e
    assert np.float32(F.exp_scale(0, 0.3)) == np.float32(F.exp_scale(3, 0.18))  # the defaults pair up


def test_subset_values_do_not_depend_on_the_request():
    cv = _volume("smooth", seed=3)
    full = F.statistics(cv, dict(local=True, nb=True, exps=EXPS, rmin=False), nthreads=1)
    for req in (dict(local=False, nb=False, exps=(), rmin=False), dict(local=True, nb=False, exps=EXPS[1:2], rmin=False)):
        part = F.statistics(cv, req, nthreads=2)
        for k, v in part.items():
            assert v.tobytes() == full[k].tobytes(), k


def test_exp_neg_bound():
    z = -np.concatenate([np.linspace(0, 90, 200_001), np.random.default_rng(0).exponential(5, 100_000)]).astype(np.float32)
    out, bits = np.empty_like(z), np.empty(z.size, np.int32)
    FK.exp_neg(z, out, bits)
    ref = np.exp(z)
    ok = z > -87
    ulp = np.abs(out[ok].view(np.int32).astype(np.int64) - ref[ok].view(np.int32))
    assert ulp.max() <= 4
    assert np.all(out[~ok] == 0) and np.all(ref[~ok] < 1.7e-38)
    sp = np.array([np.nan, -np.inf, 0.0, -0.0], np.float32)
    o = np.empty_like(sp)
    FK.exp_neg(sp, o, np.empty(4, np.int32))
    assert np.isnan(o[0]) and o[1] == 0 and o[2] == 1 and o[3] == 1


def test_batched_methods_equal_alone():
    """run_batch (the runner's hook) then each method: bitwise the method run alone."""
    rng = np.random.default_rng(5)
    cv = _volume("smooth", D=24, H=20, W=40, seed=5)
    cv[np.isnan(cv)] = np.inf
    rcv = np.ascontiguousarray(cv[:, :, ::-1])
    img = rng.integers(0, 256, (20, 40, 3)).astype(np.uint8)
    disp = rng.uniform(1, 20, (20, 40)).astype(np.float32)

    def inputs():
        return Inputs(disparity=disp, cost_volume=cv, right_cost_volume=rcv, left_image=img, right_image=img)

    names = [n for n in COST_MEASURES]
    alone = {n: get_method(n)(inputs()) for n in names}
    inp = inputs()
    methods = [get_method(n) for n in names] + [get_method("mlm", sigma=0.5)]
    F.run_batch(inp, methods)
    assert F.SLOT in inp.extra
    for n in names:
        np.testing.assert_array_equal(get_method(n)(inp), alone[n], err_msg=n)
    np.testing.assert_array_equal(get_method("mlm", sigma=0.5)(inp), get_method("mlm", sigma=0.5)(inputs()))
    # another volume on the same Inputs: the stored statistics are not used
    inp.cost_volume = np.ascontiguousarray(cv[::-1])
    assert F.cached(inp, F.request_of("msm", {})) is None
    F.release(inp)
    assert F.SLOT not in inp.extra


def test_samm_shares_the_self_volumes_with_dts():
    from confbench.methods import cost_measures as cm
    from confbench.methods.cost_measures_methods import _SELF_SLOT, _batch
    rng = np.random.default_rng(2)
    cv = _volume("smooth", D=12, H=14, W=30, seed=2)
    img = rng.integers(0, 256, (14, 30, 3)).astype(np.uint8)
    inp = Inputs(disparity=np.ones((14, 30), np.float32), cost_volume=cv, left_image=img, right_image=img)
    alone = {n: get_method(n)(Inputs(disparity=inp.disparity, cost_volume=cv, left_image=img, right_image=img))
             for n in ("samm", "dts", "dsm")}
    cm._SELF_CACHE.clear()
    _batch(inp, [get_method(n) for n in ("samm", "dts", "dsm", "msm")])
    assert _SELF_SLOT in inp.extra and len(cm._SELF_CACHE) == 1
    for n, want in alone.items():
        np.testing.assert_array_equal(get_method(n)(inp), want, err_msg=n)


def test_every_volume_measure_has_a_request():
    for n in COST_MEASURES:
        rec = get_method(n).record
        assert (F.request_of(n, get_method(n).params) is None) == (n in ("zsad", "dts")), n
        assert (rec.batch is None) == (n == "zsad"), n
        assert get_method(n).describe().get("timing") == (None if n == "zsad" else F.TIMING)


def test_runner_batch_hook_shares_time_equally():
    """confbench.run.execute._run_batches: one call of the shared hook for the cost measures of a
    task, an equal share of its time per method; a method that cannot run is left out."""
    from types import SimpleNamespace

    from confbench.run.execute import _run_batches
    cv = _volume("smooth", D=10, H=8, W=20, seed=9)
    inp = Inputs(disparity=np.ones((8, 20), np.float32), cost_volume=cv)
    todo = [SimpleNamespace(label=n, method=get_method(n)) for n in ("msm", "pkr", "mlm", "lrd")]
    shares = _run_batches(SimpleNamespace(warmup=0, isolate_timing=False), todo, inp)
    assert set(shares) == {"msm", "pkr", "mlm"}  # lrd lacks the right volume
    assert len({s["wall"] for s in shares.values()}) == 1 and all(s["n"] == 3 for s in shares.values())
    assert F.cached(inp, F.request_of("pkr", {})) is not None
    alone = _run_batches(SimpleNamespace(warmup=0, isolate_timing=False), todo[:1], Inputs(disparity=inp.disparity, cost_volume=cv))
    assert alone == {}  # a single method computes alone


def _self_pos(rng, T, H=10, W=33):
    """A random self-matching volume (T+1, H, W) with +inf cells and its offset -t volume
    (``neg[t, y, x] = pos[t, y, x + t]``, as adcensus.self_matching_volumes builds it)."""
    from confbench.inputs import adcensus_kernels as AK
    pos = (rng.random((T + 1, H, W)) * 2).astype(np.float32)
    pos[rng.random(pos.shape) < 0.1] = np.inf
    for t in range(T + 1):
        pos[t, :, :t] = np.inf
    pos[:, 4, 6] = 0.5  # a constant self curve
    neg = np.empty_like(pos)
    AK.left_to_right_volume(pos, neg, 0, T + 1)
    return pos, neg


@pytest.mark.parametrize("T", [3, 11, 40])
def test_samm_rows_equals_samm(T):
    rng = np.random.default_rng(T)
    cv = _volume("smooth", D=24, H=10, W=33, seed=T)
    cv[np.isnan(cv)] = np.inf
    T = min(T, 32)
    pos, neg = _self_pos(rng, T)
    d1 = F.statistics(cv, dict(local=False, nb=False, exps=(), rmin=False))["d1"]
    want = np.empty((10, 33))
    K.samm(cv, pos, neg, d1, want)
    for y0, y1 in ((0, 10), (3, 7)):
        got = np.full((10, 33), 7.0)
        FK.samm_rows(cv, pos, d1, y0, y1, got)
        assert got[y0:y1].tobytes() == want[y0:y1].tobytes()


@pytest.mark.parametrize("T", [1, 5, 32])
def test_dts_rows_equals_min_of_both_offsets(T):
    """dts_rows from pos alone == the minimum over pos[1:] and neg[1:] (the former numpy path)."""
    rng = np.random.default_rng(T + 100)
    pos, neg = _self_pos(rng, T)
    pos[1:, 2, :] = neg[1:, 2, :] = np.inf  # a row with no finite self cost
    want = np.minimum(pos[1:].min(axis=0), neg[1:].min(axis=0)).astype(np.float32)
    want[~np.isfinite(want)] = np.nan
    got = np.empty(want.shape, np.float32)
    FK.dts_rows(pos, 0, want.shape[0], got)
    assert np.isnan(got[2]).all()
    assert got.tobytes() == want.tobytes()
