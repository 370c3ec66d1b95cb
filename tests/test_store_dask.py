"""summarize as a Dask reduction over the store: the same numbers as the serial summarize (to
float64 rounding: partial sums are added in another order), for pooled protocols with tie tables
and pixels, one frame per partition so that every pass really merges partial results."""
import shutil

import numpy as np
import pandas as pd
import pytest

import confbench.results as results
import confbench.run as runner
from confbench.config import DatasetSpec, MethodSpec, RunConfig
from synth import make_folder_dataset

import distributed  # noqa: F401  (the dev extra .ci/run installs: a missing one fails, never skips)


@pytest.fixture(scope="module")
def pool():
    from confbench.results.dask_pool import DaskPool

    with DaskPool(workers=2, frames_per_partition=1) as p:
        yield p


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("synth"), n=3)


def _cfg(root, protocol):
    return RunConfig(datasets=[DatasetSpec(name="folder", root=str(root), label="synth")],
                     inputs=[{"name": "sgbm"}], methods=[MethodSpec(m) for m in ("ddcv", "lrc", "var")],
                     reldepth={"type": "simulated", "strength": 0.3, "seed": 0}, protocol=protocol,
                     warmup=0, repeats=1, n_boot=50)


@pytest.mark.parametrize("protocol", ["default", "sednet", {"base": "default", "extra_metrics": ["bad1", "d1"]}])
def test_dask_summarize_equals_serial(dataset, pool, tmp_path, protocol):
    serial = runner.run(_cfg(dataset, protocol), tmp_path / "serial", progress=False, log=None)
    cluster = tmp_path / "cluster"
    shutil.copytree(serial, cluster)
    for f in ("summary.csv", "curves.npz", "per_frame.csv"):
        (cluster / f).unlink()
    results.summarize(cluster, statistics=False, pool=pool)
    a, b = results.read_results(serial), results.read_results(cluster)
    num = [c for c in a.summary.columns if c != "ms_per_mp" and pd.api.types.is_numeric_dtype(a.summary[c])]
    assert len(a.summary) == 4 and list(a.summary.method) == list(b.summary.method)
    np.testing.assert_allclose(a.summary[num].to_numpy(float), b.summary[num].to_numpy(float), rtol=1e-12, atol=1e-14)
    assert set(a.curves) == set(b.curves)
    for k in a.curves:
        np.testing.assert_allclose(a.curves[k], b.curves[k], rtol=1e-12, atol=1e-14, err_msg=k)


def test_each_pass_is_a_sum_of_partitions(dataset, pool, tmp_path):
    """The cluster reduction really splits the work: one partition per stored frame, and the merged
    first-pass histogram equals the serial one."""
    from confbench.metrics.protocol import get_protocol
    from confbench.metrics.selection import pass_hist_hi
    from confbench.results.folder import entry_frames, load_frames, pooled_reduction

    out = runner.run(_cfg(dataset, "default"), tmp_path / "run", progress=False, log=None)
    entries = entry_frames(out, "synth", "sgbm", "var")
    red = pooled_reduction(out, entries, pool).for_method(get_protocol("default"), False)
    assert len(red.partitions) == 3
    serial = pooled_reduction(out, entries).for_method(get_protocol("default"), False)
    assert len(serial.partitions) == 1
    h = red.total(pass_hist_hi)
    assert h.sum() == sum(p[0].size for p in load_frames(out, entries))
    np.testing.assert_array_equal(h, serial.total(pass_hist_hi))


def test_binned_bootstrap_frames_on_the_cluster_equal_serial(dataset, pool, tmp_path):
    """The statistics step bins large entries' frames on the cluster: the same tables."""
    from confbench.metrics.protocol import get_protocol
    from confbench.results import replicates

    out = runner.run(_cfg(dataset, "default"), tmp_path / "run", progress=False, log=None)
    meta = results.read_run_json(out)
    for meth in ("var", "ddcv", "optimal"):
        a, na = replicates.replicate_frames(out, "synth", "sgbm", meth, meta, get_protocol("default"), 0, 64)
        b, nb = replicates.replicate_frames(out, "synth", "sgbm", meth, meta, get_protocol("default"), 0, 64, pool)
        assert na == nb and "64 quantile bins" in na and [f for f, _ in a] == [f for f, _ in b]
        for (_, x), (_, y) in zip(a, b):
            np.testing.assert_array_equal(x[3].values, y[3].values)
            np.testing.assert_array_equal(x[3].counts, y[3].counts)
            np.testing.assert_allclose(x[3].sums, y[3].sums, rtol=1e-15)
