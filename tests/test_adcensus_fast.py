"""The AD-Census kernels rewritten for speed (issue #24) against the kernels they replace,
kept as the reference in confbench.inputs.adcensus_kernels: bitwise equal outputs."""
import cv2
import numpy as np
import pytest

from confbench.inputs import adcensus as A
from confbench.inputs import adcensus_kernels as K


@pytest.mark.parametrize("hw,hh", [(4, 3), (1, 1), (3, 0), (0, 2), (5, 5)])
def test_census_padded_equals_census(hw, hh):
    rng = np.random.default_rng(hw * 7 + hh)
    g = rng.integers(0, 256, (23, 41)).astype(np.uint8)
    g[5:9, 10:20] = 77  # ties with the centre
    assert np.array_equal(A._census(g, hw, hh), K.census(g, hw, hh))
    assert np.array_equal(A._census(g, hw, hh, None, 2), K.census(g, hw, hh))


@pytest.mark.parametrize("diag", [False, True])
@pytest.mark.parametrize("dy", [1, -1])
def test_sgm_vertical_fused_equals_sgm_vertical(diag, dy):
    rng = np.random.default_rng(3)
    D, H, W = 17, 13, 29
    C = (rng.random((D, H, W)) * 2).astype(np.float32)
    C[rng.random(C.shape) < 0.1] = 0.5  # ties
    for d in range(D):
        C[d, :, :d] = np.inf
    S0 = rng.random((D, H, W)).astype(np.float32)
    S1 = S0.copy()
    P1, P2, sc = np.float32(0.5), np.float32(1.5), np.float32(1 / 8)
    K.sgm_vertical(C, S0, P1, P2, dy, diag, sc)
    K.sgm_vertical_fused(C, S1, P1, P2, dy, diag, sc)
    assert S0.tobytes() == S1.tobytes()


def test_matcher_volume_equals_reference_pipeline():
    """compute_adcensus (fast kernels) == the same pipeline on the reference kernels, bitwise."""
    rng = np.random.default_rng(0)
    base = cv2.GaussianBlur(rng.integers(0, 256, (30, 90, 3)).astype(np.uint8), (3, 3), 0)
    L, R = np.ascontiguousarray(base[:, 6:]), np.ascontiguousarray(base[:, :-6])
    p = A.resolve_params("adcensus-sgm", L.shape[1], None, dict(num_disparities=16))
    luts = A._luts(p)
    gl, gr = cv2.cvtColor(L, cv2.COLOR_RGB2GRAY), cv2.cvtColor(R, cv2.COLOR_RGB2GRAY)
    raw = A._box(A._raw(L, R, K.census(gl, 4, 3), K.census(gr, 4, 3), luts, 16, False, None, 1), 2, False, None, 1)
    S = np.empty_like(raw)
    P1, P2, sc = np.float32(p["p1"]), np.float32(p["p2"]), np.float32(1 / 8)
    K.sgm_horizontal(raw, S, P1, P2, sc, 0, raw.shape[1])
    K.sgm_vertical(raw, S, P1, P2, 1, True, sc)
    K.sgm_vertical(raw, S, P1, P2, -1, True, sc)
    for threads in (1, 2):
        m = A.compute_adcensus(L, R, "adcensus-sgm", params=dict(num_disparities=16, threads=threads),
                               with_right=False, right_volume=False)
        assert m.cost_volume.tobytes() == S.tobytes()


@pytest.mark.parametrize("params", [{}, dict(box_radius=1), dict(box_radius=0), dict(box_radius=3, census_width=5)])
def test_self_matching_neg_is_pos_reindexed(params):
    """neg by re-indexing pos == neg computed as the right-view raw + box volume (bitwise)."""
    rng = np.random.default_rng(1)
    img = cv2.GaussianBlur(rng.integers(0, 256, (20, 50, 3)).astype(np.uint8), (3, 3), 0)
    p = A.resolve_params("adcensus", 50, None, params)
    c = K.census(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY), p["census_width"] // 2, p["census_height"] // 2)
    r, T = int(p["box_radius"]), 17
    want = A._box(A._raw(img, img, c, c, A._luts(p), T + 1, True, None, 1), r, True, None, 1)
    for threads in (1, 2):
        pos, neg = A.self_matching_volumes(img, T, params, threads=threads)
        assert neg.tobytes() == want.tobytes()


@pytest.mark.parametrize("right_view", [False, True])
@pytest.mark.parametrize("cw,ch", [(9, 7), (3, 3)])
def test_raw_costs_table_equals_raw_costs(right_view, cw, ch):
    rng = np.random.default_rng(4)
    L = rng.integers(0, 256, (11, 37, 3)).astype(np.uint8)
    R = rng.integers(0, 256, (11, 37, 3)).astype(np.uint8)
    L[:, :5] = 0
    R[:, :5] = 255  # the largest AD index (765)
    p = A.resolve_params("adcensus", 37, None, dict(census_width=cw, census_height=ch))
    luts = A._luts(p)
    cl = K.census(cv2.cvtColor(L, cv2.COLOR_RGB2GRAY), cw // 2, ch // 2)
    cr = K.census(cv2.cvtColor(R, cv2.COLOR_RGB2GRAY), cw // 2, ch // 2)
    for D in (1, 20, 36):  # D <= W - 1 (resolve_params caps it)
        want = np.empty((D, 11, 37), np.float32)
        K.raw_costs(L, R, cl, cr, luts[0], luts[1], want, 0, 11, right_view)
        for threads in (1, 2):
            got = A._raw(L, R, cl, cr, luts, D, right_view, None, threads)
            assert got.tobytes() == want.tobytes()


def _serial_min_step():
    """The horizontal SGM step before issue #24 (one serial chain for the minimum over d)."""
    import numba as nb

    @nb.njit(nogil=True, fastmath=K._FM)
    def step(prev, cur, cost, P1, P2):
        D = cost.shape[0]
        m = K.INF
        for d in range(1, D + 1):
            m = min(m, prev[d])
        mp2 = m + P2
        for d in range(1, D + 1):
            b = min(prev[d], min(prev[d - 1], prev[d + 1]) + P1)
            cur[d] = cost[d - 1] + min(b, mp2) - m
    return step


@pytest.mark.parametrize("D", [1, 2, 7, 8, 9, 16, 23, 192])
def test_sgm_step_equals_the_serial_minimum_step(D):
    """The 8-chain minimum of ``_sgm_step`` gives the former step's output bit for bit."""
    ref = _serial_min_step()
    rng = np.random.default_rng(D)
    P1, P2 = np.float32(0.5), np.float32(1.5)
    for trial in range(20):
        prev = np.full(D + 2, np.inf, np.float32)
        prev[1:-1] = (rng.random(D) * 3).astype(np.float32)
        if trial % 3 == 0:
            prev[1:-1][rng.random(D) < 0.3] = np.inf
        if trial % 5 == 0:
            prev[1:-1] = 0.25  # ties
        cost = (rng.random(D) * 2).astype(np.float32)
        a, b = np.full(D + 2, np.inf, np.float32), np.full(D + 2, np.inf, np.float32)
        K._sgm_step(prev, a, cost, P1, P2)
        ref(prev, b, cost, P1, P2)
        assert a.tobytes() == b.tobytes()


def test_sgm_horizontal_equals_the_serial_minimum_kernel():
    """Whole horizontal pass: the current kernel == the same kernel compiled with the former step."""
    import types

    import numba as nb

    f, g = K.sgm_horizontal.py_func, K.sgm_horizontal_row.py_func
    row = nb.njit(nogil=True, fastmath=K._FM)(
        types.FunctionType(g.__code__, {**vars(K), "_sgm_step": _serial_min_step()}, g.__name__))
    ref = nb.njit(nogil=True, fastmath=K._FM)(
        types.FunctionType(f.__code__, {**vars(K), "sgm_horizontal_row": row}, f.__name__))
    rng = np.random.default_rng(7)
    P1, P2, sc = np.float32(0.5), np.float32(1.5), np.float32(1 / 8)
    for D, H, W in [(17, 5, 33), (1, 3, 9), (8, 2, 16), (40, 3, 47), (192, 2, 260)]:
        C = (rng.random((D, H, W)) * 2).astype(np.float32)
        C[rng.random(C.shape) < 0.1] = 0.5
        for d in range(D):
            C[d, :, :d] = np.inf
        S0, S1, S2 = np.empty_like(C), np.empty_like(C), np.empty_like(C)
        K.sgm_horizontal(C, S0, P1, P2, sc, 0, H)
        ref(C, S1, P1, P2, sc, 0, H)
        assert S0.tobytes() == S1.tobytes()
        A._horizontal(C, S2, P1, P2, sc, 0, H)  # the matcher's (OpenCV transposes)
        assert S2.tobytes() == S0.tobytes()


@pytest.mark.parametrize("D,H,W,threads,halo", [(17, 13, 29, 2, 3), (5, 40, 64, 2, 4), (8, 70, 200, 3, 5),
                                                (3, 9, 40, 2, 10), (1, 20, 30, 2, 2), (2, 33, 17, 2, 2)])
def test_vertical_column_bands_equal_the_serial_sweep(D, H, W, threads, halo):
    """The 2+-thread vertical sweep (column bands with halos refreshed every ``halo`` rows) ==
    sgm_vertical_fused bitwise, diagonals on and off, both directions; rows not a multiple of the
    halo and bands as narrow as it (the fall-back to one band is taken where W < 2 * halo * threads)."""
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(D * 100 + W)
    C = (rng.random((D, H, W)) * 2).astype(np.float32)
    C[rng.random(C.shape) < 0.1] = 0.5
    for d in range(D):
        C[d, :, :d] = np.inf
    P1, P2, sc = np.float32(0.5), np.float32(1.5), np.float32(1 / 8)
    with ThreadPoolExecutor(threads) as pool:
        for diag in (True, False):
            for dy in (1, -1):
                S0 = rng.random((D, H, W)).astype(np.float32)
                S1 = S0.copy()
                K.sgm_vertical_fused(C, S0, P1, P2, dy, diag, sc)
                A._vertical(C, S1, P1, P2, dy, diag, sc, pool, threads, halo=halo)
                assert S0.tobytes() == S1.tobytes()

