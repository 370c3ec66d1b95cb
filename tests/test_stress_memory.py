"""Quick checks of the stress benchmark's pieces (benchmarks/stress.py) and of the runner's
bounded-memory summarize: pooled curves stream the store a frame at a time and give the same files."""
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import confbench.results as results
import confbench.run as runner
from confbench.config import DatasetSpec, MethodSpec, RunConfig

from synth import make_folder_dataset

from helpers import stress_data as stress  # noqa: E402  (tests/ is on sys.path: no insert)
from confbench.memory import RSSSampler  # noqa: E402
from confbench.results.compare import compare_folders  # noqa: E402


def test_upsampled_scene_is_a_kitti_frame_with_disparities_scaled():
    """The benchmark renders at HALF size and upsamples to SHAPE: disparities scale with the width."""
    rng = np.random.default_rng(4)
    sc = {v: rng.integers(0, 255, stress.HALF, dtype=np.uint8) for v in ("left", "right")}
    sc["gt"] = np.full(stress.HALF, 10.0, np.float32)
    up = stress._upsample_scene(sc)
    assert stress.SHAPE == (375, 1242)
    assert {k: v.shape for k, v in up.items()} == {"left": stress.SHAPE, "right": stress.SHAPE, "gt": stress.SHAPE}
    assert up["gt"].dtype == np.float32 and np.allclose(up["gt"], 10.0 * 1242 / 621)


def test_right_view_disparity_matches_a_loop():
    rng = np.random.default_rng(3)
    d = rng.uniform(0.5, 9.5, (7, 23)).astype(np.float32)
    d[2, 5] = np.nan
    got = stress.right_view_disparity(d)
    want = np.full(d.shape, -np.inf)
    for y in range(d.shape[0]):
        for x in range(d.shape[1]):
            if np.isfinite(d[y, x]):
                xr = int(np.rint(x - d[y, x]))
                if 0 <= xr < d.shape[1]:
                    want[y, xr] = max(want[y, xr], d[y, x])
    want[~np.isfinite(want)] = np.nan
    np.testing.assert_array_equal(got, want.astype(np.float32))


def test_sparse_gt_and_degrade_are_deterministic_and_shaped():
    gt = np.full((40, 60), 12.0, np.float32)
    s1, s2 = stress.sparse_gt(gt, 5), stress.sparse_gt(gt, 5)
    np.testing.assert_array_equal(s1, s2)
    assert not np.isfinite(s1[:12]).any()                       # top 30 % of rows: no GT
    frac = np.isfinite(s1[12:]).mean()
    assert 0.3 < frac < 0.5                                     # ~40 % kept below
    assert not np.array_equal(np.isfinite(s1), np.isfinite(stress.sparse_gt(gt, 6)))
    net = stress.NETWORKS[3]
    a = stress.degrade(gt, net, np.random.default_rng(1))
    b = stress.degrade(gt, net, np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)
    assert a.dtype == np.float32 and 0.02 < np.isnan(a).mean() < 0.4
    st = stress.stack_from(a)
    assert st.shape == (4,) + a.shape and st.dtype == np.float32
    np.testing.assert_array_equal(st[0], a)


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    root = make_folder_dataset(tmp_path_factory.mktemp("stress-synth"), n=3)
    cfg = RunConfig(datasets=[DatasetSpec(name="folder", root=str(root), label="synth")],
                    inputs=[{"name": "bm"}], methods=[MethodSpec("da"), MethodSpec("db")],
                    reldepth="none", warmup=0, repeats=1, save_maps=0)
    return runner.run(cfg, tmp_path_factory.mktemp("stress-run") / "run", progress=False, log=None)


def _files(out):
    return {n: (out / n).read_bytes() for n in ("per_frame.csv", "summary.csv")}


def test_summarize_streams_the_store_and_gives_identical_files(run_folder, monkeypatch):
    """summarize again from the stored payloads: the same files, bit for bit; pooled curves read
    the payloads through the reduction one frame at a time (each decoded payload is dropped
    before the next is read)."""
    from confbench.results import folder

    before = _files(run_folder)
    with np.load(run_folder / "curves.npz") as z:
        curves = {k: z[k].copy() for k in z.files}
    live, peak, orig = [0], [0], folder.load_frames

    def counting(out, entries, *args, **kw):
        for part in orig(out, entries, *args, **kw):
            live[0] += 1
            peak[0] = max(peak[0], live[0])
            yield part
            live[0] -= 1

    monkeypatch.setattr(folder, "load_frames", counting)
    results.summarize(run_folder, statistics=False)
    assert peak[0] == 1
    assert _files(run_folder) == before
    with np.load(run_folder / "curves.npz") as z:
        assert sorted(z.files) == sorted(curves)
        for k in z.files:
            np.testing.assert_array_equal(z[k], curves[k])


def test_compare_folders_ignores_timing_only(run_folder, tmp_path):
    b = tmp_path / "b"
    shutil.copytree(run_folder, b)
    assert compare_folders(run_folder, b)["identical"]
    pf = pd.read_csv(b / "per_frame.csv", keep_default_na=False, na_values=[""])
    pf.loc[0, "time_ms"] = 12345.0
    pf.loc[0, "host"] = "elsewhere"
    pf.to_csv(b / "per_frame.csv", index=False)
    assert compare_folders(run_folder, b)["identical"]
    ok = pf.index[pf.status == "ok"][0]
    pf.loc[ok, "auc"] = pf.loc[ok, "auc"] + 1e-6
    pf.to_csv(b / "per_frame.csv", index=False)
    r = compare_folders(run_folder, b)
    assert not r["identical"] and r["per_frame.csv"]["differing_cells"] == 1


def test_rss_sampler_keeps_the_peak_of_each_phase(monkeypatch):
    """Deterministic: the sampler's bookkeeping with a scripted RSS reading."""
    import confbench.memory as memory

    readings = iter([100.0, 100.0, 180.0, 120.0, 90.0] + [90.0] * 1000)
    monkeypatch.setattr(memory, "vmrss_mb", lambda: next(readings))
    s = RSSSampler(interval=3600)            # the thread takes one sample, then waits
    s.sample()                               # setup: 100
    s.set_phase("big")                       # setup: 100, big: 180
    s.sample()                               # big: 120 (peak stays 180)
    s.set_phase("after")                     # big: 90, after: 90
    assert s.peaks == {"setup": 100.0, "big": 180.0, "after": 90.0}


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux /proc")
def test_vmrss_sees_an_allocation_in_a_fresh_process():
    """In a small fresh interpreter (not a ~1 GB pytest process whose freed memory may be reused)
    touching 64 MiB raises VmRSS by about that much."""
    import subprocess

    code = ("import numpy as np; from confbench.memory import vmrss_mb, maxrss_mb; b = vmrss_mb(); "
            "a = np.ones(64 * 2**20 // 8); print(b, vmrss_mb(), maxrss_mb())")
    before, after, peak = map(float, subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                                    check=True).stdout.split())
    assert after - before >= 60 and peak >= after - 1
