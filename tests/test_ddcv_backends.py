"""DDCV backends and per-host dispatch: every backend bitwise equal to the NumPy reference on
random and edge-case inputs, the AVX2 design compiled without AVX-512 on any x86 host, and the
backend choice (env override, measured choice cached per host, clear errors). No timing."""
import json
import re

from pathlib import Path

import numpy as np
import pytest

from confbench.errors import ConfigError
from confbench.methods.ddcv import dispatch, jit
from confbench.methods.ddcv.irgen import AVX2, AVX512
from confbench.methods.ddcv.paper import ddcv_confidence
from confbench.methods.ddcv.params import paper_spec, ref_weights_1d, ref_weights_int
from confbench.methods.ddcv.refvariant import ddcv_ref_confidence, resolve_ref_backend

SIMD = [f"simd-{i.name}" for i in (AVX512, AVX2) if not jit.isa_missing(i)]
ALL = ["numba", *SIMD, "numba-auto"]


def _check_all(D, R, **kw):
    ref, g = ddcv_confidence(D, R, backend="numpy", return_gamma=True, **kw)
    for b in ALL:
        c, gb = ddcv_confidence(D, R, backend=b, return_gamma=True, **kw)
        np.testing.assert_array_equal(c, ref, err_msg=f"{b} {D.shape} {kw}")
        assert gb == g or (np.isnan(g) and np.isnan(gb)), b
    return ref


def _random(H, W, seed, nan=0.1, inf=0.02, zero=0.05):
    rng = np.random.default_rng(seed)
    R = rng.normal(size=(H, W)).astype(np.float32)
    D = (3 * R + 20 + rng.normal(scale=1.0, size=(H, W))).astype(np.float32)
    D[rng.random((H, W)) < zero] = 0.0
    D[rng.random((H, W)) < nan] = np.nan
    D[rng.random((H, W)) < inf] = np.inf
    R[rng.random((H, W)) < inf] = -np.inf
    R[rng.random((H, W)) < nan / 2] = np.nan
    return D, R


@pytest.mark.parametrize("shape", [(1, 1), (1, 2), (1, 7), (1, 9), (1, 31), (2, 3), (3, 1),
                                   (4, 8), (5, 15), (7, 17), (9, 23), (13, 49), (17, 255), (33, 65)])
def test_every_backend_equals_reference_random(shape):
    for seed in range(3):
        _check_all(*_random(*shape, seed))


@pytest.mark.parametrize("kw", [dict(), dict(vc="as-printed"), dict(count_centre=True),
                                dict(radius=1), dict(radius=8), dict(radius=2, dilation=4),
                                dict(gamma_radius=16), dict(gamma=0.0), dict(gamma=1e30),
                                dict(prior_orientation="farther")], ids=str)
def test_every_backend_equals_reference_options(kw):
    _check_all(*_random(21, 77, 4), **kw)


def test_edge_values():
    """All-NaN, all-zero, constant, +-inf-only maps, zero disparity, huge and tiny values."""
    H, W = 6, 37
    z = np.zeros((H, W), np.float32)
    for D, R in [(np.full((H, W), np.nan, np.float32), z), (z, z), (z + 5, z + 1),
                 (np.full((H, W), np.inf, np.float32), z), (z, np.full((H, W), -np.inf, np.float32))]:
        out = _check_all(D, R)
        assert np.isfinite(out).all()
    rng = np.random.default_rng(9)
    D = (rng.integers(-3, 3, (H, W)) * np.float32(3e38)).astype(np.float32)  # overflowing differences
    R = (rng.integers(-3, 3, (H, W)) * np.float32(1e-45)).astype(np.float32)  # denormal
    _check_all(D, R)
    _check_all(R, D)


def test_one_row_and_one_column_frames():
    for shape in [(1, 1242), (375, 1), (1, 16), (16, 1), (2, 2)]:
        _check_all(*_random(*shape, seed=2))


def test_float64_and_strided_inputs():
    D, R = _random(19, 60, 5)
    _check_all(D.astype(np.float64), R.astype(np.float64))
    _check_all(D[:, ::2], R[:, ::2])
    _check_all(D.T, R.T)


@pytest.mark.parametrize("isa", [AVX512, AVX2], ids=lambda i: i.name)
def test_kernels_use_their_instruction_set(isa):
    """The AVX2 design is compiled without any AVX-512 register or instruction (on an AVX-512
    host too: that is how its code for AVX2-only CPUs is tested here); AVX-512 uses zmm."""
    if jit.isa_missing(isa):
        pytest.skip(f"host lacks {jit.isa_missing(isa)}")
    s = paper_spec()
    w1 = tuple(float(x) for x in ref_weights_1d(6, "gaussian", 10.0))
    odi, odj, wq, _ = ref_weights_int(6, 4, "gaussian", 10.0)
    kernels = {"gamma": s.forward_pairs(True), "votes": s.forward_pairs(),
               "ref-votes": tuple((int(a), int(b) // 4, int(w)) for a, b, w in zip(odi, odj, wq)),
               "ref-den-h": w1, "ref-den-v": (4, w1),
               "ref-gamma": ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1), (0, 0))}
    for kind, offsets in kernels.items():
        asm = jit.kernel(kind, offsets, isa).asm
        zmm, ymm = len(re.findall(r"%zmm\d+", asm)), len(re.findall(r"%ymm\d+", asm))
        kreg = len(re.findall(r"%k[1-7]\b", asm))
        many = 100 if kind in ("gamma", "votes", "ref-votes", "ref-gamma") else 10
        if isa is AVX2:
            assert zmm == 0 and kreg == 0 and ymm > many, (kind, zmm, kreg, ymm)
        else:
            assert zmm > many, (kind, zmm)


def test_qaligned_vote_design_on_avx512_equals_window_design(monkeypatch):
    """The vote design for registers without masks, generated for 16 lanes, counts the same
    votes as the AVX-512 window design (both compiled here on an AVX-512 host)."""
    from confbench.methods.ddcv import irgen, runtime

    if "simd-avx512" not in SIMD:
        pytest.skip("host lacks AVX-512")
    D, R = _random(29, 101, 3)
    spec = paper_spec()
    ref = ddcv_confidence(D, R, backend="numpy")
    monkeypatch.setitem(irgen.VOTE_DESIGN, "avx512", "qaligned")
    monkeypatch.setattr(jit, "_CACHE", {})
    out, _ = runtime.paper_simd(np.ascontiguousarray(D), np.ascontiguousarray(R), spec, AVX512)
    np.testing.assert_array_equal(out, ref)


@pytest.mark.parametrize("isa", [AVX512, AVX2], ids=["avx512", "avx2"])
def test_object_code_cache_is_used_checked_and_equal(isa, tmp_path, monkeypatch):
    """The kernels' object code is compiled once per host into the cache and loaded from it in a
    later process (here: an emptied in-process cache); a damaged file is compiled again and
    rewritten, never loaded; results are bitwise the NumPy reference's every time."""
    from confbench.methods.ddcv import runtime

    if jit.isa_missing(isa):
        pytest.skip(f"host lacks {isa.name}")
    monkeypatch.setenv("CONFBENCH_CACHE", str(tmp_path))
    D, R = _random(23, 77, 5)
    ref = ddcv_confidence(D, R, backend="numpy")
    hows = []
    for damage in (False, False, True):
        monkeypatch.setattr(jit, "_CACHE", {})
        if damage:
            for f in (tmp_path / "ddcv-kernels").glob("*.o"):
                b = bytearray(f.read_bytes())
                b[len(b) // 2] ^= 0xFF
                f.write_bytes(bytes(b))
        out, _ = runtime.paper_simd(np.ascontiguousarray(D), np.ascontiguousarray(R), paper_spec(), isa)
        np.testing.assert_array_equal(out, ref)
        hows.append(sorted({k.how for k in jit._CACHE.values()}))
        files = sorted((tmp_path / "ddcv-kernels").glob("*.o"))
        assert len(files) == len(jit._CACHE) and all(jit._cached_object(f) is not None for f in files)
    assert hows == [["compiled"], ["cached"], ["compiled"]]
    k = next(iter(jit._CACHE.values()))
    assert jit.object_path(k.ir, isa) in files and jit.object_path(k.ir + " ", isa) not in files
    assert "zmm" in k.asm if isa is AVX512 else "ymm" in k.asm   # assembly still on demand


def test_forced_backend_errors():
    D, R = _random(8, 20, 0)
    for b in SIMD:
        with pytest.raises(ConfigError, match=f"backend '{b}' handles uniform weights"):
            ddcv_confidence(D, R, backend=b, weights="gaussian")
        with pytest.raises(ConfigError, match="reach 9"):
            ddcv_confidence(D, R, backend=b, radius=3, dilation=3)
    with pytest.raises(ConfigError, match="backend"):
        ddcv_ref_confidence(D, R, backend="avx9")
    with pytest.raises(ConfigError, match="backend"):
        ddcv_confidence(D, R, backend="avx9")


def test_unrunnable_backend_is_one_line_error(monkeypatch):
    monkeypatch.setattr(jit, "host_cpu", lambda: ("fakecpu", ("avx", "sse2")))
    monkeypatch.setattr(jit, "isa_missing", lambda isa: tuple(f for f in isa.need if f not in ("avx", "sse2")))
    with pytest.raises(ConfigError) as e:
        dispatch.check_runnable("simd-avx512")
    msg = str(e.value)
    assert "\n" not in msg and "simd-avx512" in msg and "avx512f" in msg and "fakecpu" in msg
    assert dispatch.candidates() == ["numba-auto"]


def test_env_override(monkeypatch):
    monkeypatch.setenv(dispatch.ENV, "numba-auto")
    c = dispatch.selected_backend()
    assert (c.backend, c.how) == ("numba-auto", "env") and "numba" in c.isa
    monkeypatch.setenv(dispatch.ENV, "simd-avx9")
    with pytest.raises(ConfigError, match="CONFBENCH_DDCV_BACKEND='simd-avx9'"):
        dispatch.selected_backend()
    monkeypatch.setenv(dispatch.ENV, "numpy")
    D, R = _random(7, 19, 1)
    np.testing.assert_array_equal(ddcv_confidence(D, R), ddcv_confidence(D, R, backend="numpy"))


def test_measured_choice_is_cached_per_host(monkeypatch, tmp_path):
    monkeypatch.delenv(dispatch.ENV, raising=False)
    monkeypatch.setenv("CONFBENCH_CACHE", str(tmp_path))
    calls = []
    monkeypatch.setattr(dispatch, "measure", lambda b, variant="ddcv": calls.append(list(b)) or
                        {x: float(i + 1) for i, x in enumerate(b)})
    monkeypatch.setattr(dispatch, "_MEMO", {})
    c = dispatch.selected_backend()
    assert c.how == "measured" and c.backend == dispatch.candidates()[0] and len(calls) == 1
    rec = json.loads(dispatch.cache_path().read_text())
    assert rec["backend"] == c.backend and rec["cpu"] == jit.host_cpu()[0]
    assert dispatch.cache_path().parent == tmp_path / "ddcv-dispatch"
    assert jit.host_cpu()[0] in dispatch.cache_path().name
    monkeypatch.setattr(dispatch, "_MEMO", {})
    c2 = dispatch.selected_backend()
    assert c2.how == "cached" and c2.backend == c.backend and len(calls) == 1
    d = c2.as_dict()
    assert set(d) >= {"backend", "isa", "cpu", "how", "ms_per_mp"}


_RACER = """
import json, os, sys, time
from pathlib import Path
from confbench.methods.ddcv import dispatch
log, folder = sys.argv[1], Path(sys.argv[2])
me = os.getpid()
(folder / f"ready-{me}").write_text("")
while len(list(folder.glob("ready-*"))) < 2:     # a barrier: both processes start selecting together
    time.sleep(0.005)
def measure(backends, variant="ddcv"):
    with open(log, "a") as f:
        f.write("measure\\n")
    # hold the measuring window open until the other process is blocked on the dispatch lock
    other = next(int(p.name.split("-")[1]) for p in folder.glob("ready-*") if p.name != f"ready-{me}")
    for _ in range(2000):
        try:
            wchan = Path(f"/proc/{other}/wchan").read_text()
        except OSError:
            wchan = ""
        if "lock" in wchan:
            with open(log, "a") as f:
                f.write("other blocked on the lock\\n")
            break
        time.sleep(0.005)
    return {b: float(i + 1) for i, b in enumerate(backends)}
dispatch.measure = measure
print(json.dumps(dispatch.selected_backend().as_dict()))
"""


def test_processes_starting_at_once_measure_the_dispatch_once(tmp_path):
    """Two processes on a fresh cache (a pool's workers on a fresh install) start selecting at once
    (a barrier); the one that measures keeps its measuring window open until the other is blocked
    on the lock (its /proc wchan), so the test proves the lock: fails if both time the candidates."""
    import os
    import subprocess
    import sys

    if not Path("/proc/self/wchan").exists():
        pytest.skip("host lacks /proc/<pid>/wchan (not Linux)")
    env = {k: v for k, v in os.environ.items() if k != dispatch.ENV}
    env["CONFBENCH_CACHE"] = str(tmp_path / "cache")
    log, folder = tmp_path / "log", tmp_path / "barrier"
    folder.mkdir()
    procs = [subprocess.Popen([sys.executable, "-c", _RACER, str(log), str(folder)], env=env, stdout=subprocess.PIPE,
                              text=True) for _ in range(2)]
    outs = [json.loads(p.communicate(timeout=120)[0]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert log.read_text().splitlines() == ["measure", "other blocked on the lock"]
    assert sorted(o["how"] for o in outs) == ["cached", "measured"]
    assert outs[0]["backend"] == outs[1]["backend"] == dispatch.candidates()[0]
    assert outs[0]["ms_per_mp"] == outs[1]["ms_per_mp"]


def test_dispatch_candidates_agree_bitwise():
    spec = paper_spec()
    D, R = dispatch.synthetic_maps(40, 90)
    outs = [dispatch.run_backend(b, D, R, spec) for b in dispatch.candidates()]
    for o, g in outs[1:]:
        np.testing.assert_array_equal(o, outs[0][0])
        assert g == outs[0][1]


REF = ["numba", *SIMD, "numba-auto"]


def _check_ref(D, R, right=None, **kw):
    ref, g = ddcv_ref_confidence(D, R, right, backend="numpy", return_gamma=True, **kw)
    for b in REF:
        c, gb = ddcv_ref_confidence(D, R, right, backend=b, return_gamma=True, **kw)
        np.testing.assert_array_equal(c, ref, err_msg=f"ddcv-ref {b} {D.shape} {kw}")
        assert gb == g or (np.isnan(g) and np.isnan(gb)), b


@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (2, 3), (5, 15), (9, 23), (26, 49), (50, 131)])
def test_ref_every_backend_equals_reference_random(shape):
    for seed in range(2):
        D, R = _random(*shape, seed)
        _check_ref(np.abs(D), R)
        _check_ref(D, R)  # zero and negative disparities: invalid taps


@pytest.mark.parametrize("kw", [dict(), dict(weights="uniform"), dict(radius=3, dilation=1),
                                dict(radius=8, dilation=2), dict(radius=2, dilation=3),
                                dict(gamma=0.0), dict(gamma_radius=2), dict(prior_orientation="farther"),
                                dict(direction_factor=0.0, flat_px=0.0)], ids=str)
def test_ref_every_backend_equals_reference_options(kw):
    D, R = _random(33, 70, 6)
    _check_ref(np.abs(D), R, **kw)


def test_ref_left_right_step_every_backend():
    D, R = _random(24, 61, 7)
    D = np.abs(D)
    right = (D + np.random.default_rng(0).normal(scale=0.5, size=D.shape)).astype(np.float32)
    _check_ref(D, R, right)


def test_ref_simd_window_limit():
    D, R = _random(12, 40, 1)
    for b in ("simd-avx512", "simd-avx2"):
        if b not in SIMD:
            with pytest.raises(ConfigError, match=b):
                ddcv_ref_confidence(D, R, backend=b)
            continue
        with pytest.raises(ConfigError, match=f"'{b}' handles radius <= 8"):
            ddcv_ref_confidence(D, R, backend=b, radius=9)
    np.testing.assert_array_equal(ddcv_ref_confidence(D, R, radius=9),
                                  ddcv_ref_confidence(D, R, radius=9, backend="numpy"))


@pytest.mark.parametrize("design,rows", [("window", None), ("qaligned", None), ("prmw", None),
                                         ("qaligned", 2), ("prmw", 3)])
def test_ref_vote_designs_on_avx512_equal_reference(monkeypatch, design, rows):
    """Every against-vote design of the reference variant (the AVX-512 window design, and the
    designs for registers without masks generated for 16 lanes, in one kernel or split by
    rows) sums the same integer weights as the NumPy reference."""
    from confbench.methods.ddcv import irgen_ref

    if "simd-avx512" not in SIMD:
        pytest.skip("host lacks AVX-512")
    monkeypatch.setitem(irgen_ref.REF_VOTE_DESIGN, "avx512", design)
    monkeypatch.setitem(irgen_ref.REF_ROWS_PER_KERNEL, "avx512", rows)
    monkeypatch.setattr(jit, "_CACHE", {})
    for kw in (dict(), dict(radius=8, dilation=2), dict(radius=2, dilation=3)):
        D, R = _random(29, 101, 3)
        D = np.abs(D)
        np.testing.assert_array_equal(ddcv_ref_confidence(D, R, backend="simd-avx512", **kw),
                                      ddcv_ref_confidence(D, R, backend="numpy", **kw), err_msg=str(kw))


def test_ref_dispatch_is_its_own_measured_choice(monkeypatch, tmp_path):
    """ddcv-ref has its own measured choice per host (its own cache file), independent of the
    paper variant's; "numba" runs it, and numba-auto beyond the SIMD kernels' reach."""
    monkeypatch.delenv(dispatch.ENV, raising=False)
    monkeypatch.setenv("CONFBENCH_CACHE", str(tmp_path))
    monkeypatch.setattr(dispatch, "_MEMO", {})
    calls = []

    def fake(backends, variant="ddcv"):  # the paper variant prefers the first, ddcv-ref the last
        calls.append(variant)
        n = len(backends)
        return {b: float(i + 1 if variant == "ddcv" else n - i) for i, b in enumerate(backends)}

    monkeypatch.setattr(dispatch, "measure", fake)
    cands = dispatch.candidates()
    c = dispatch.selected_backend(variant="ddcv-ref")
    assert (c.backend, c.how, c.variant) == (cands[-1], "measured", "ddcv-ref")
    assert dispatch.selected_backend().backend == cands[0] and calls == ["ddcv-ref", "ddcv"]
    path = dispatch.cache_path("ddcv-ref")
    assert path.name.startswith("ref-") and path != dispatch.cache_path() and path.exists()
    assert json.loads(path.read_text())["variant"] == "ddcv-ref"
    assert resolve_ref_backend("numba", 6) == cands[-1]
    monkeypatch.setattr(dispatch, "_MEMO", {})
    c2 = dispatch.selected_backend(variant="ddcv-ref")
    assert (c2.backend, c2.how) == (c.backend, "cached") and len(calls) == 2
    # a SIMD choice: used within the kernels' reach, numba-auto beyond it
    if SIMD:
        monkeypatch.setattr(dispatch, "measure", lambda b, variant="ddcv": {x: (0.0 if x == SIMD[-1] else 1.0) for x in b})
        monkeypatch.setattr(dispatch, "_MEMO", {})
        assert dispatch.selected_backend(refresh=True, variant="ddcv-ref").backend == SIMD[-1]
        assert resolve_ref_backend("numba", 6) == SIMD[-1]
        assert resolve_ref_backend("numba", 9) == "numba-auto"
    with pytest.raises(ConfigError, match="variant"):
        dispatch.selected_backend(variant="ddcv-fast")


def test_env_override_applies_to_ddcv_ref(monkeypatch):
    for b in [*SIMD, "numba-auto", "numpy"]:
        monkeypatch.setenv(dispatch.ENV, b)
        c = dispatch.selected_backend(variant="ddcv-ref")
        assert (c.backend, c.how, c.variant) == (b, "env", "ddcv-ref")
        assert resolve_ref_backend("numba", 6) == b
    D, R = _random(9, 30, 2)
    np.testing.assert_array_equal(ddcv_ref_confidence(np.abs(D), R),
                                  ddcv_ref_confidence(np.abs(D), R, backend="numpy"))


def test_backend_record_for_run_records():
    from confbench.methods.ddcv import backend_record

    rec = backend_record("ddcv", {"radius": 5, "backend": "numba"})
    assert rec["backend"] in dispatch.COMPILED and rec["isa"] and rec["dispatch"]["backend"]
    assert "/" not in rec["dispatch"].get("cache", "")   # the cache file by name: no folder of this machine
    assert backend_record("ddcv", {"weights": "gaussian"})["backend"] in ("numba-auto", "numpy")
    assert backend_record("ddcv", {"backend": "numpy"})["backend"] == "numpy"
    rr = backend_record("ddcv-ref", {})
    assert rr["backend"] in dispatch.COMPILED and rr["dispatch"]["variant"] == "ddcv-ref"
    assert rr["backend"] == dispatch.selected_backend(variant="ddcv-ref").backend
    assert backend_record("ddcv-ref", {"radius": 9})["backend"] == "numba-auto"
    with pytest.raises(ConfigError):
        backend_record("ddcv", {"backend": "simd-avx2", "weights": "gaussian"})


def test_ref_edge_values_every_backend():
    """ddcv-ref on all-NaN, all-zero, constant and infinite maps, 1-row / 1-column frames and
    tile tails of every length: every backend bitwise equal to the reference (gamma too)."""
    H, W = 6, 37
    z = np.zeros((H, W), np.float32)
    for D, R in [(np.full((H, W), np.nan, np.float32), z), (z, z), (z + 5, z + 1),
                 (np.full((H, W), np.inf, np.float32), z), (z + 3, np.full((H, W), -np.inf, np.float32))]:
        _check_ref(D, R)
    for shape in [(1, 1242), (375, 1), (1, 16), (16, 1), (2, 2), (3, 17), (4, 33)]:
        D, R = _random(*shape, seed=5)
        _check_ref(np.abs(D), R)
    # constant disparity: gamma = inf, so direction_factor 0 gives t_dir = 0·inf = NaN (no
    # vote from the sign rules) and the other thresholds are inf
    R = np.random.default_rng(3).normal(size=(H, W)).astype(np.float32)
    for kw in (dict(), dict(direction_factor=0.0), dict(gamma=0.0, direction_factor=0.0)):
        _check_ref(z + 5, R, **kw)


@pytest.mark.skipif(not SIMD, reason="no explicit-SIMD backend runs on this host")
@pytest.mark.parametrize("nthreads", [1, 2, 3])
def test_paper_simd_scratch_reuse_independent_calls(nthreads):
    """The explicit-SIMD paper pipeline keeps its intermediates (padded maps, vote buffers,
    column counts) in per-thread scratch arrays reused across calls: consecutive calls with other
    shapes, inputs and options (fused dilation-1 and unfused dilation-4 votes) each equal the
    reference, results returned earlier are not modified by later calls, and scratch left dirty
    (vote buffers not zero, maps garbage) does not leak into a result."""
    from confbench.methods.ddcv import runtime
    from confbench.methods.ddcv.params import kernel_ready

    cases = [((21, 77), 1, dict()), ((9, 23), 2, dict(radius=2, dilation=4)),
             ((33, 65), 3, dict(count_centre=True)), ((21, 77), 4, dict(radius=1)),
             ((1, 31), 5, dict()), ((50, 131), 6, dict(radius=8))]
    for b in SIMD:
        isa = dispatch.SIMD_ISA[b]
        kept = []
        for shape, seed, kw in cases * 2:
            for a in getattr(runtime._SCRATCH, "arrays", {}).values():
                a.view(np.uint8).fill(0xA5)  # dirty scratch: must be overwritten or zeroed
            D, R = _random(*shape, seed)
            ref, g = ddcv_confidence(D, R, backend="numpy", return_gamma=True, **kw)
            c, gb = runtime.paper_simd(kernel_ready(D), kernel_ready(R), paper_spec(**kw), isa, nthreads)
            np.testing.assert_array_equal(c, ref, err_msg=f"{b} {shape} {kw} {nthreads} threads")
            assert gb == g
            assert not any(np.shares_memory(c, a) for a in runtime._SCRATCH.arrays.values())
            kept.append((c, c.copy()))
        for c, copy in kept:
            np.testing.assert_array_equal(c, copy)


@pytest.mark.parametrize("nthreads", [1, 2, 3])
def test_run_blocks_after_order_and_errors(nthreads):
    """``runtime.run_blocks(after=...)``: every job runs once, never before the jobs it is
    after (random short jobs, a chain and fan-ins); a job's exception reaches the caller; a
    dependency on a later job is refused."""
    import threading
    import time

    from confbench.methods.ddcv import runtime

    rng = np.random.default_rng(nthreads)
    n = 40
    after = [tuple(int(d) for d in rng.choice(i, size=min(i, int(rng.integers(0, 4))), replace=False))
             if i else () for i in range(n)]
    after[n - 1] = tuple(range(n - 1))
    lock, done, bad = threading.Lock(), [], []

    def job(i):
        def run():
            with lock:
                if not all(d in done for d in after[i]):
                    bad.append(i)
            time.sleep(float(rng.random()) * 1e-3)
            with lock:
                done.append(i)
        return run

    for _ in range(3):
        done.clear()
        runtime.run_blocks([job(i) for i in range(n)], nthreads, after)
        assert sorted(done) == list(range(n)) and not bad

    def boom():
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        runtime.run_blocks([lambda: None, boom, lambda: None, lambda: None], nthreads, [(), (0,), (1,), ()])
    if nthreads > 1:
        with pytest.raises(ValueError, match="earlier job"):
            runtime.run_blocks([lambda: None, lambda: None], nthreads, [(1,), ()])
