"""The results store (confbench.results.store): payloads sized by the protocol, exactly equal to
the every-pixel store in every preset, codecs that round-trip, tie tables against brute force."""
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import confbench.results as results
import confbench.run as runner
from confbench.config import DatasetSpec, MethodSpec, RunConfig
from confbench.errors import ConfigError
from confbench.metrics.protocol import get_protocol
from confbench.results import store
from synth import make_folder_dataset

METHODS = ("ddcv", "lrc", "var", "da")      # tie-heavy (ddcv, lrc), continuous (var), in between (da)
PROTOCOLS = {
    "default": "default",
    "sednet": {"base": "sednet", "ties": "exact"},   # as shipped it sorts ties like the script (as "sort" below)
    "poggi": "poggi",
    "laf": "laf",
    "extra": {"base": "default", "extra_metrics": ["bad2", "d1"], "baselines": True},
    "sort": {"base": "default", "ties": "sort"},
}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("synth"), n=3)


def _cfg(root, protocol, mode):
    return RunConfig(datasets=[DatasetSpec(name="folder", root=str(root), label="synth")],
                     inputs=[{"name": "sgbm"}], methods=[MethodSpec(m) for m in METHODS],
                     reldepth={"type": "simulated", "strength": 0.3, "seed": 0}, protocol=protocol,
                     warmup=0, repeats=1, n_boot=200, store=mode)


@pytest.fixture(scope="module")
def runs(dataset, tmp_path_factory):
    base = tmp_path_factory.mktemp("store")
    out = {}
    for name, proto in PROTOCOLS.items():
        for mode in ("exact", "pixels"):
            out[name, mode] = runner.run(_cfg(dataset, proto, mode), base / f"{name}-{mode}", progress=False, log=None)
    return out


def _payload_kinds(out):
    kinds = {}
    for f in sorted(Path(out, "tasks").rglob("*.npz")):
        with np.load(f) as z:
            kinds[f.name] = store.decode(z)[0]
    return kinds


def _task_bytes(out):
    return sum(f.stat().st_size for f in Path(out, "tasks").rglob("*.npz"))


@pytest.mark.parametrize("name", list(PROTOCOLS))
def test_exact_store_equals_every_pixel_store(runs, name):
    a, b = results.read_results(runs[name, "exact"]), results.read_results(runs[name, "pixels"])
    sa = a.summary.drop(columns=["ms_per_mp"]).sort_values(["method"]).reset_index(drop=True)
    sb = b.summary.drop(columns=["ms_per_mp"]).sort_values(["method"]).reset_index(drop=True)
    assert list(sa.columns) == list(sb.columns) and len(sa) == len(METHODS) + 1
    num = [c for c in sa.columns if pd.api.types.is_numeric_dtype(sa[c])]
    np.testing.assert_allclose(sa[num].to_numpy(float), sb[num].to_numpy(float), rtol=1e-9, atol=1e-12)
    assert (sa.drop(columns=num) == sb.drop(columns=num)).all().all()
    assert set(a.curves) == set(b.curves)
    for k in a.curves:
        np.testing.assert_allclose(a.curves[k], b.curves[k], rtol=1e-9, atol=1e-12, err_msg=k)
    ia = json.loads((runs[name, "exact"] / "statistics.json").read_text())["intervals"]
    ib = json.loads((runs[name, "pixels"] / "statistics.json").read_text())["intervals"]
    assert set(ia) == set(ib) and ia["auc"]
    for col in ia:
        assert set(ia[col]) == set(ib[col])
        for entry, x in ia[col].items():
            for k in ("est", "lo", "hi"):
                assert x[k] == pytest.approx(ib[col][entry][k], rel=1e-9, abs=1e-12, nan_ok=True), (name, entry, k)


def test_payloads_follow_the_protocol(runs):
    # per-image protocols aggregate rows and curves: no payload at all
    for name in ("poggi", "laf"):
        assert _payload_kinds(runs[name, "exact"]) == {}
        assert set(_payload_kinds(runs[name, "pixels"]).values()) == {"frame", "pixels"}
    # pooled with exact ties: LRC (few distinct values) as a tie table, VAR (continuous) as pixels
    for name in ("default", "sednet", "extra"):
        kinds = _payload_kinds(runs[name, "exact"])
        assert kinds["m-lrc.npz"] == "table", (name, kinds)
        assert kinds["m-var.npz"] == "pixels" and kinds["frame.npz"] == "frame", (name, kinds)
        assert _task_bytes(runs[name, "exact"]) < _task_bytes(runs[name, "pixels"]), name
        for m in [k for k in ("m-ddcv.npz", "m-lrc.npz") if kinds[k] == "table"]:
            a = next(Path(runs[name, "exact"], "tasks").rglob(m)).stat().st_size
            b = next(Path(runs[name, "pixels"], "tasks").rglob(m)).stat().st_size
            assert a < b, (name, m, a, b)
    # tie order matters under ties = "sort": every method keeps its pixels
    assert set(_payload_kinds(runs["sort", "exact"]).values()) == {"frame", "pixels"}


def test_frames_keep_gt_only_where_a_d1_figure_needs_it(runs):
    def frame_arrays(out):
        f = next(Path(out, "tasks").rglob("frame.npz"))
        with np.load(f) as z:
            return set(store.decode(z)[1])

    assert frame_arrays(runs["default", "exact"]) == {"err"}
    assert frame_arrays(runs["sednet", "exact"]) == {"err", "gt"}      # d1_auc
    assert frame_arrays(runs["extra", "exact"]) == {"err", "gt"}       # a d1 criterion
    assert frame_arrays(runs["default", "pixels"]) == {"err", "gt"}


def test_store_mode_is_part_of_the_key(dataset, runs, tmp_path):
    import shutil

    out = tmp_path / "switch"
    shutil.copytree(runs["default", "exact"], out)
    lines = []
    runner.run(_cfg(dataset, "default", "pixels"), out, progress=False, log=lines.append)
    assert not any("reusing" in s for s in lines), lines          # nothing computed under 'exact' reused
    assert set(_payload_kinds(out).values()) == {"frame", "pixels"}


def test_iter_pixels_refuses_a_tie_table_naming_the_mode(runs):
    with pytest.raises(ConfigError, match=r'mode = "pixels"'):
        list(results.iter_pixels(runs["default", "exact"], "synth", "sgbm", "ddcv"))
    px = list(results.iter_pixels(runs["default", "pixels"], "synth", "sgbm", "ddcv"))
    assert len(px) == 3 and all(c.dtype == np.float32 for _, _, c, _ in px)


def test_store_mode_is_checked_in_the_config(tmp_path):
    from confbench.config import load_config

    p = tmp_path / "c.toml"
    p.write_text('[[datasets]]\nname = "sample"\n[store]\nmode = "binned"\n')
    with pytest.raises(ConfigError, match="unknown store mode 'binned'"):
        load_config(p)
    p.write_text('[[datasets]]\nname = "sample"\n[store]\nmode = "pixels"\n')
    assert load_config(p).store == "pixels"


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int64, np.uint8])
def test_codec_round_trips(dtype):
    rng = np.random.default_rng(3)
    cases = [np.zeros(0, dtype), (rng.random(70_000) * 100).astype(dtype),     # incompressible-ish
             np.repeat(np.arange(7), 20_000).astype(dtype),                    # very compressible
             rng.integers(0, 3, (4, 999)).astype(dtype)]                        # 2-D
    if np.issubdtype(dtype, np.floating):
        cases.append(np.array([-np.inf, 0.0, 1.5, np.inf, -1e-30], dtype))
    for a in cases:
        entries = store.encode({"x": a}, "test")
        kind, back = store.decode(entries)
        assert kind == "test" and back["x"].dtype == a.dtype and back["x"].shape == a.shape
        assert back["x"].tobytes() == a.tobytes()
    codec = lambda a: json.loads(bytes(store.encode({"x": a}, "t")["__payload__"]))["arrays"]["x"]["codec"]  # noqa: E731
    noise = np.frombuffer(rng.bytes(80_000), dtype=dtype)
    assert codec(noise) == "raw"                                  # incompressible bytes stay as they are
    assert codec(cases[2]) != "raw" and store.encoded_size(store.encode({"x": cases[2]}, "t")) < cases[2].nbytes / 20


def test_tie_table_against_brute_force():
    rng = np.random.default_rng(0)
    conf = rng.integers(0, 9, 5000).astype(np.float32)
    conf[:5] = -np.inf
    err = rng.random(5000).astype(np.float32) * 4
    rows = store.table_rows(get_protocol({"base": "default", "extra_metrics": ["bad2"]}), err, None)
    t = store.tie_table(conf, rows)
    assert np.all(np.diff(t.values) > 0) and t.values.dtype == np.float32
    for v, n, s0, s1 in zip(t.values, t.counts, t.sums[0], t.sums[1]):
        sel = conf == v
        assert n == sel.sum()
        assert s0 == pytest.approx(err[sel].astype(np.float64).sum(), rel=1e-12)
        assert s1 == (err[sel] > 2).sum()


def test_a_table_is_chosen_only_when_smaller():
    p = get_protocol("default")
    rng = np.random.default_rng(1)
    err = rng.random(20_000).astype(np.float32)
    few = rng.integers(0, 50, 20_000).astype(np.float32)
    many = rng.random(20_000).astype(np.float32)
    kind = lambda c: store.decode(store.method_payload(c, err, None, p, "exact"))[0]   # noqa: E731
    assert kind(few) == "table" and kind(many) == "pixels"
    assert store.method_payload(few, err, None, get_protocol("poggi"), "exact") is None
    assert kind_of_pixels_mode(few, err) == "pixels"


def kind_of_pixels_mode(c, err):
    return store.decode(store.method_payload(c, err, err, get_protocol("default"), "pixels"))[0]


def test_binned_replicates_bound_memory_and_stay_close(runs, monkeypatch, tmp_path):
    """Above EXACT_ITEMS an entry's bootstrap resamples binned frames: few items per frame, its
    all-frames AUC close to the exact one, the interval close to the exact interval, and
    statistics.json says which entries were binned."""
    from confbench.metrics.stats import bootstrap_pooled
    from confbench.results import replicates, statistics

    out = runs["default", "exact"]
    meta = results.read_run_json(out)
    p = get_protocol("default")
    sm = results.read_results(out).summary.set_index("method")
    for meth in ("var", "ddcv", "optimal"):
        exact, note0 = replicates.replicate_frames(out, "synth", "sgbm", meth, meta, p)
        binned, note = replicates.replicate_frames(out, "synth", "sgbm", meth, meta, p, exact_items=0, bins=256)
        assert note0 is None and "256 quantile bins" in note
        assert all(f[3].values.size <= 2 * 256 + 1 for _, f in binned)
        assert sum(int(f[3].counts.sum()) for _, f in binned) == sm.loc[meth, "n_pixels"]
        a = bootstrap_pooled([f for _, f in exact], p, 300, 0)
        b = bootstrap_pooled([f for _, f in binned], p, 300, 0)
        assert a["est"] == pytest.approx(sm.loc[meth, "auc"], rel=1e-9)
        assert b["est"] == pytest.approx(a["est"], rel=2e-3), meth
        assert b["lo"] == pytest.approx(a["lo"], rel=1e-2) and b["hi"] == pytest.approx(a["hi"], rel=1e-2), meth
    monkeypatch.setattr(replicates, "EXACT_ITEMS", 0)
    monkeypatch.setattr(replicates.replicate_frames, "__defaults__", (0, 256, None))
    import shutil

    out = shutil.copytree(out, tmp_path / "copy")
    statistics.compute_statistics(out, n_boot=100)
    iv = json.loads((out / "statistics.json").read_text())["intervals"]["auc"]["synth|sgbm|var"]
    assert "binned replicates" in iv["note"] and iv["est"] == pytest.approx(sm.loc["var", "auc"], rel=1e-12)
    assert iv["binned_est"] == pytest.approx(iv["est"], rel=2e-3) and iv["lo"] < iv["est"] < iv["hi"]
