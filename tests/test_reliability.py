"""Reliability (issue 9, part 3): the quick parts of benchmarks/reliability.py as tests.

A small fuzz sample through every reader and through ``datasets check`` on mutated trees, one real
SIGKILL of a ``confbench run`` subprocess followed by a resume compared with an uninterrupted run,
and the bad-input scenarios (exit code 1 and one ``confbench: error:`` line naming the file, or a
counted skip). Everything runs on generated data.
"""
import json
import random
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


from helpers import reliability as rel  # noqa: E402  (tests/ is on sys.path: no insert)


# ----------------------------------------------------------------------------- the harness can fail


def test_classifier_flags_crashes_and_broken_conventions(tmp_path):
    p = tmp_path / "x.pfm"

    def boom():
        raise ValueError("not a confbench error")

    assert rel.classify(boom, rel.v_disp, p)[0] == "other"
    assert rel.classify(lambda: np.zeros((2, 2), np.float64), rel.v_disp, p)[0] == "other"  # wrong dtype
    assert rel.classify(lambda: np.zeros((2, 2), np.float32), rel.v_disp, p)[0] == "other"  # 0 must be NaN
    assert rel.classify(lambda: np.full((2, 2), np.inf, np.float32), rel.v_float2d, p)[0] == "other"
    assert rel.classify(lambda: np.zeros((2, 2, 3), np.uint8), rel.v_mask, p)[0] == "other"
    assert rel.classify(lambda: np.ones((2, 2), np.float32), rel.v_disp, p)[0] == "ok"
    from confbench.errors import FormatError

    def fmt():
        raise FormatError(p, "bad")

    out, detail, named = rel.classify(fmt, rel.v_disp, p)
    assert out == "error" and named and detail.startswith("FormatError")


def test_seeds_are_valid_files():
    """Unmutated seeds decode, so the fuzz starts from real files (else every case would be an error)."""
    from confbench.io import read_disparity, read_image

    seeds = rel.make_seeds()
    import tempfile

    with tempfile.TemporaryDirectory() as td:
        for name in ("pfm_le", "pfm_be", "kitti_png16", "npy_f32", "npz_two", "tiff_f32"):
            suf, data = seeds[name]
            p = Path(td) / f"{name}{suf}"
            p.write_bytes(data)
            d = read_disparity(p)
            assert d.shape == (12, 17) and np.isnan(d[0, :3]).all()
        p = Path(td) / "rgb.png"
        p.write_bytes(seeds["rgb_png8"][1])
        assert read_image(p).shape == (12, 17, 3)


# ----------------------------------------------------------------------------- fuzzing


def test_fuzz_readers_sample(tmp_path):
    readers, _ = rel.make_readers()
    n = 12 * len(readers)
    with rel.quiet_fd2():
        cases = rel.fuzz_readers(n, random.Random(1), tmp_path / "files")
    assert len(cases) == n and {c["reader"] for c in cases} == {r[0] for r in readers}
    others = [c for c in cases if c["outcome"] == "other"]
    assert not others, others[:3]
    k = {c["outcome"] for c in cases}
    assert k == {"error", "ok"}
    errs = [c for c in cases if c["outcome"] == "error"]
    assert sum(c["names_file"] for c in errs) / len(errs) > 0.95  # messages name the file


def test_fuzz_dataset_trees_sample(tmp_path):
    with rel.quiet_fd2():
        cases = rel.fuzz_datasets(9, 2, random.Random(2), tmp_path / "trees")
    assert {c["dataset"] for c in cases} == {"kitti2015", "middlebury", "folder"}
    bad = [c for c in cases if c["outcome"] == "other" or c.get("run_outcome") == "other"]
    assert not bad, bad
    assert any(c["outcome"] == "error" for c in cases)


def test_npy_negative_dimension_is_a_format_error(tmp_path):
    """Found by the fuzzer: a .npy header with shape (-1, 17) made np.frombuffer raise ValueError."""
    import io

    from confbench.errors import FormatError
    from confbench.io import read_disparity, read_npy

    b = io.BytesIO()
    np.save(b, np.ones((12, 17), np.float32))
    p = tmp_path / "neg.npy"
    p.write_bytes(b.getvalue().replace(b"(12, 17)", b"(-1, 17)")[:-1])
    for reader in (read_npy, read_disparity):
        with pytest.raises(FormatError, match="negative dimension"):
            reader(p)


def test_check_decodes_images_fully(tmp_path):
    """A PNG with a good header but truncated data is a problem for 'datasets check' (it was missed)."""
    from confbench.cli import main

    root = rel.build_folder(tmp_path / "ds", n=2)
    p = root / "right" / "f001.png"
    b = p.read_bytes()
    p.write_bytes(b[: len(b) // 2])
    with rel.quiet_fd2():
        assert main(["datasets", "check", "--dataset", "folder", "--root", str(root)]) == 1


# ----------------------------------------------------------------------------- kill -9


def test_sigkill_and_resume_lose_nothing(tmp_path):
    res = rel.kill_test(tmp_path, kills=1, frames=6, rng=random.Random(3), shape=(40, 56), log=None,
                        wait_choices=(1,), max_delay=0.02, methods="da", in_process_ref_and_final=True)
    assert res["kills"] == 1, res["cycles"]  # retried on an empty folder until a kill landed mid-run
    c = res["cycles"][-1]
    assert c["killed"] and c["rc"] == -9 and c["tasks_before"] == 0, c  # a real SIGKILL in the middle of the run
    assert 1 <= c["tasks_after"] < res["tasks"] == 12, c
    f = res["final"]
    assert f["rc"] == 0 and f["finished_tasks_recomputed"] == 0
    assert f["resume_line"].startswith(f"resuming: {c['tasks_after']} of 12")
    assert f["tasks_recomputed"] == 12 - c["tasks_after"]
    cmp_ = res["compare"]
    assert cmp_["rows_lost"] == 0 and cmp_["rows_differing"] == 0 and cmp_["rows_extra"] == 0
    assert cmp_["rows_ref"] == 12 * 2  # (da, optimal) per task
    assert cmp_["unreadable"] == [] and cmp_["summary_equal"] and cmp_["curves_equal"]
    assert cmp_["status"] == "complete" and cmp_["task_files"] == 12


def test_compare_detects_a_lost_row(tmp_path):
    """The comparison used above is able to fail."""
    import shutil

    import pandas as pd

    res = tmp_path / "a"
    import confbench.run as runner
    from confbench.config import DatasetSpec, MethodSpec, RunConfig

    data = rel.build_folder(tmp_path / "ds", n=2, shape=(32, 40))
    cfg = RunConfig(datasets=[DatasetSpec(name="folder", root=str(data))], inputs=[{"name": "sgbm"}],
                    methods=[MethodSpec("da")], reldepth="none", warmup=0)
    runner.run(cfg, res, progress=False, log=None)
    b = tmp_path / "b"
    shutil.copytree(res, b)
    pf = pd.read_csv(b / "per_frame.csv")
    pf.iloc[:-1].to_csv(b / "per_frame.csv", index=False)
    out = rel.compare_folders(res, b)
    assert out["rows_lost"] == 1
    pf.loc[0, "auc"] += 1
    pf.to_csv(b / "per_frame.csv", index=False)
    assert rel.compare_folders(res, b)["rows_differing"] == 1


# ----------------------------------------------------------------------------- bad inputs


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory):
    return rel.build_bad_inputs(tmp_path_factory.mktemp("bad"), n=2, shape=(40, 56))


SCENARIO_NAMES = [
    "wrong-resolution prediction (half the frame's size)",
    "wrong-resolution prediction, with --skip-missing",
    "half-written (truncated) PNG prediction",
    "NaN-filled prediction map",
    "colour-mapped PNG given as disparity",
    "RAFT-style negative disparity (.npy)",
    "RAFT-style negative disparity, with --negate",
    "missing frame in a prediction folder",
    "missing frame in a prediction folder, with --skip-missing",
    "prediction folder does not exist",
    "empty GT (all-invalid GT of one frame)",
    "truncated GT file in the dataset",
    "missing right image: datasets check",
    "missing right image: run",
    "missing right image: run --skip-missing",
    "depth-like prior (larger = farther) declared as closer",
    "unknown method name (ddvc)",
    "config: typo'd top-level key (protocl)",
    "config: typo'd [timing] key (repeat)",
    "config: typo'd dataset key (rot)",
    "config: typo'd method key (parms)",
    "config: typo'd input key (fromat)",
    "config: typo'd relative-depth key (strenght)",
    "results folder from another config (--out reused)",
    "results folder with a corrupt run.json",
]


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_bad_input(scenarios, name):
    sc = {s["name"]: s for s in scenarios}[name]
    with rel.quiet_fd2():
        r = rel.run_scenario(sc, subprocess_cli=False)
    assert r["escaped"] is None, r
    if sc["expect"] == "error":
        assert r["rc"] == 1, r
        assert "\n" not in r["message"] and sc["needle"] in r["message"], r
    elif sc["expect"] == "skip":
        assert r["rc"] == 0 and r["n_skip_lines"] >= 1 and sc["needle"] in r["message"], r
    elif sc["expect"] == "warn":
        assert r["rc"] == 0 and "anti-correlated" in r["message"], r
        o = Path(sc["argv"][sc["argv"].index("--out") + 1])
        meta = json.loads((o / "run.json").read_text())
        assert any("anti-correlated" in w for w in meta["warnings"])
    assert r["as_expected"], r


def test_all_scenarios_are_covered(scenarios):
    names = {s["name"] for s in scenarios}
    assert set(SCENARIO_NAMES) <= names
    # the others only check that valid variants still run (exit 0): the fixes above must not refuse them
    assert names - set(SCENARIO_NAMES) == {"the same prior with --reldepth-orientation farther",
                                           "a correctly oriented prior (reference)"}


def test_spearman_orientation_check():
    """prior_disparity_spearman against a brute-force Spearman (scipy) and its sign conventions."""
    from scipy.stats import spearmanr

    from confbench.run import prior_disparity_spearman

    rng = np.random.default_rng(0)
    disp = rng.uniform(1, 50, (30, 40)).astype(np.float32)
    disp[:3] = np.nan
    closer = (2 * disp + rng.normal(0, 5, disp.shape)).astype(np.float32)
    depth = (1.0 / closer).astype(np.float32)
    ok = np.isfinite(disp)
    ref = spearmanr(closer[ok], disp[ok]).correlation
    assert np.isclose(prior_disparity_spearman(closer, disp), ref, atol=1e-9)
    assert prior_disparity_spearman(depth, disp) < -0.5 < 0.5 < prior_disparity_spearman(closer, disp)
    assert prior_disparity_spearman(closer[:5, :5], disp[:5, :5]) is None  # too few pixels
    assert prior_disparity_spearman(np.ones_like(disp), disp) is None  # constant prior
    # the subsample keeps the estimate close
    big = rng.uniform(1, 50, (600, 700)).astype(np.float32)
    pr = big + rng.normal(0, 20, big.shape).astype(np.float32)
    assert abs(prior_disparity_spearman(pr, big, max_pixels=50_000) - spearmanr(pr.ravel(), big.ravel()).correlation) < 0.02
