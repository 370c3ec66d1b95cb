"""A run computes what it says, on what it says, or stops and says why (issue #13).

Each test here failed on the earlier main (runner.py): wrong scales accepted, precomputed
confidences scored against every input, CLI flags ignored with --config, failures exiting 0,
a broken plugin reported as an unknown name, ...
"""
import json

import cv2
import numpy as np
import pandas as pd
import pytest

from confbench.cli import main
from confbench.io.pfm import read_pfm, write_pfm

from synth import make_folder_dataset
from test_metrics_presets import poggi_reference, sednet_reference


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("silent"), n=3)


FRAMES = ("f000", "f001", "f002")


def gt_of(ds, fid):
    return read_pfm(ds / "gt" / f"{fid}.pfm")


def noisy_preds(ds, folder, seed=0, sigma=0.7):
    """Predictions = GT + noise (no holes), float PFM; returns {frame: disparity}."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    out = {}
    for fid in FRAMES:
        g = gt_of(ds, fid)
        d = np.where(np.isfinite(g), g, 5.0) + rng.normal(0, sigma, g.shape).astype(np.float32)
        d = np.clip(d, 0.5, None).astype(np.float32)
        write_pfm(folder / f"{fid}.pfm", d)
        out[fid] = d
    return out


def run_cli(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


BASE = ["--methods", "da", "--reldepth", "none", "--no-plots", "--quiet"]


# ------------------------------------------------------------------ 2. wrong scales are refused

def _png_preds(ds, folder, mult, dtype=np.uint16):
    folder.mkdir(parents=True, exist_ok=True)
    for fid in FRAMES:
        g = gt_of(ds, fid)
        v = np.where(np.isfinite(g), np.round(g * mult), 0)
        cv2.imwrite(str(folder / f"{fid}.png"), v.astype(dtype))
    return folder


@pytest.mark.parametrize("mult, extra, needle", [
    (32, [], r"values look 8x too small.*is this a x32 PNG\? use scale=32"),        # x32 read as KITTI x256
    (1, [], r"values look 2[0-9][0-9]x too small.*is this a x1 PNG\? use scale=1"),         # whole pixels read as x256
    (256, [":fmt=png:scale=1"], r"values look 256x too large.*is this a x256 PNG\? use scale=256"),
])
def test_wrong_scale_is_refused_before_any_work(ds, tmp_path, capsys, mult, extra, needle, method_calls):
    import re

    preds = _png_preds(ds, tmp_path / "p", mult)
    out = tmp_path / "out"
    rc, stdout, err = run_cli(["run", "--dataset", "folder", "--root", str(ds), "--pred",
                               f"net={preds}{''.join(extra)}", "--out", str(out)] + BASE, capsys)
    assert rc == 1 and re.search(needle, err), err
    assert "f000.png" in err and len(err.strip().splitlines()) == 1 and stdout == ""
    assert not (out / "tasks").exists() and method_calls == []  # no method ran: refused before any work


def test_right_scale_runs_and_override_is_recorded(ds, tmp_path, capsys):
    preds = _png_preds(ds, tmp_path / "p", 32)
    rc, _, err = run_cli(["run", "--dataset", "folder", "--root", str(ds), "--pred", f"net={preds}:fmt=png:scale=32",
                          "--out", str(tmp_path / "ok")] + BASE, capsys)
    assert rc == 0, err
    out = tmp_path / "forced"
    rc, _, err = run_cli(["run", "--dataset", "folder", "--root", str(ds), "--pred", f"net={preds}",
                          "--no-sanity-check", "--out", str(out)] + BASE, capsys)
    assert rc == 0 and "WARNING" in err and "sanity check" in err
    meta = json.loads((out / "run.json").read_text())
    assert any("sanity check" in o for o in meta["overrides"])
    assert any("8x too small" in o for o in meta["overrides"])
    assert "sanity check" in (out / "tables" / "table2.md").read_text()


# ------------------------------------------------------------------ 3. precomputed confidence bound to its input

def _sigma_maps(folder):
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(5)
    for fid in FRAMES:
        np.save(folder / f"{fid}.npy", rng.random((72, 104)).astype(np.float32))
    return folder


def test_sednet_maps_bind_to_their_input(ds, tmp_path, capsys):
    p1, p2 = noisy_preds(ds, tmp_path / "a", 1), noisy_preds(ds, tmp_path / "b", 2)
    sig = _sigma_maps(tmp_path / "sigma")
    common = ["run", "--dataset", "folder", "--root", str(ds), "--pred", f"SEDNet={tmp_path / 'a'}",
              "--pred", f"IGEV={tmp_path / 'b'}", "--methods", "da,sednet", "--param", f"sednet.root={sig}",
              "--param", "sednet.kind=sigma", "--reldepth", "none", "--no-plots", "--quiet"]
    # the two inputs differ on every frame, so scoring sednet against the wrong one would show
    assert all(not np.array_equal(p1[f], p2[f]) for f in FRAMES)
    # the method's name matches the input SEDNet (case-insensitive): bound to it only
    out = tmp_path / "bound"
    rc, _, err = run_cli(common + ["--out", str(out)], capsys)
    assert rc == 0, err
    pf = pd.read_csv(out / "per_frame.csv")
    assert set(pf[pf.method == "sednet"].input) == {"SEDNet"}
    assert set(pf[pf.method == "da"].input) == {"SEDNet", "IGEV"}
    meta = json.loads((out / "run.json").read_text())
    assert meta["methods"]["sednet"]["bound_input"] == "SEDNet"
    # with inputs of other names the binding must be said
    rc, _, err = run_cli([a.replace("SEDNet=", "mine=") for a in common] + ["--out", str(tmp_path / "x")], capsys)
    assert rc == 1 and "say which with input" in err and "--bind" in err
    rc, _, err = run_cli([a.replace("SEDNet=", "mine=") for a in common] + ["--bind", "sednet=mine",
                                                                           "--out", str(tmp_path / "y")], capsys)
    assert rc == 0, err
    # explicitly everywhere
    rc, _, err = run_cli(common + ["--bind", "sednet=*", "--out", str(tmp_path / "all")], capsys)
    pf = pd.read_csv(tmp_path / "all" / "per_frame.csv")
    assert rc == 0 and set(pf[pf.method == "sednet"].input) == {"SEDNet", "IGEV"}


# ------------------------------------------------------------------ 4. the one evaluation path, end to end

def _conf_maps(ds, folder, preds, seed=9):
    """Confidence = -|error| + noise (continuous: no ties), as .npy files."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    out = {}
    for fid in FRAMES:
        g = gt_of(ds, fid)
        c = (-np.abs(np.nan_to_num(preds[fid] - g)) + rng.normal(0, 0.5, g.shape)).astype(np.float32)
        np.save(folder / f"{fid}.npy", c)
        out[fid] = c
    return out


@pytest.mark.parametrize("protocol", ["sednet", "poggi"])
def test_cli_protocol_equals_independent_script(ds, tmp_path, capsys, protocol):
    preds = noisy_preds(ds, tmp_path / "p", seed=4, sigma=2.5)
    confs = _conf_maps(ds, tmp_path / "c", preds)
    out = tmp_path / protocol
    rc, _, err = run_cli(["run", "--dataset", "folder", "--root", str(ds), "--pred", f"net={tmp_path / 'p'}",
                          "--methods", "precomputed", "--param", f"precomputed.root={tmp_path / 'c'}",
                          "--protocol", protocol, "--reldepth", "none", "--no-plots", "--quiet", "--out", str(out)],
                         capsys)
    assert rc == 0, err
    sm = pd.read_csv(out / "summary.csv").set_index("method")
    frames = [(np.nan_to_num(gt_of(ds, f), nan=0.0, posinf=0.0), preds[f], confs[f]) for f in FRAMES]
    if protocol == "sednet":
        ref = sednet_reference(frames)
        assert np.isclose(sm.loc["precomputed", "auc"], ref["auc"], rtol=1e-9, atol=1e-9)
        assert np.isclose(sm.loc["optimal", "auc"], ref["opt_auc"], rtol=1e-9, atol=1e-9)
    else:
        auc, opt = poggi_reference(frames)
        assert np.isclose(sm.loc["precomputed", "auc"], auc, rtol=1e-9, atol=1e-12)
        assert np.isclose(sm.loc["optimal", "auc"], opt, rtol=1e-9, atol=1e-12)


# ------------------------------------------------------------------ 6. failures never exit 0

def test_param_typo_fails_before_any_work(ds, tmp_path, capsys, method_calls):
    rc, _, err = run_cli(["run", "--dataset", "folder", "--root", str(ds), "--inputs", "sgbm", "--methods", "da",
                          "--param", "da.radiuss=3", "--reldepth", "none", "--out", str(tmp_path / "o")], capsys)
    assert rc == 1 and "radiuss" in err and "did you mean 'radius'" in err
    assert method_calls == [] and not (tmp_path / "o").exists()
    # the spy does see the work of a run that goes ahead (so the check above can fail)
    rc, _, err = run_cli(["run", "--dataset", "folder", "--root", str(ds), "--inputs", "sgbm", "--methods", "da",
                          "--param", "da.radius=3", "--reldepth", "none", "--no-plots", "--quiet",
                          "--out", str(tmp_path / "ok")], capsys)
    assert rc == 0 and "da" in method_calls, err


def test_bad_config_value_is_refused(ds, tmp_path, capsys):
    sig = _sigma_maps(tmp_path / "sigma")
    noisy_preds(ds, tmp_path / "p")
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'methods = [{{name = "sednet", params = {{root = "{sig}", kind = "logsigma"}}}}]\n'
                   f'reldepth = "none"\n[[datasets]]\nname = "folder"\nroot = "{ds}"\n'
                   f'[[inputs]]\nname = "SEDNet"\ntype = "files"\nroot = "{tmp_path / "p"}"\n')
    rc, _, err = run_cli(["run", "--config", str(cfg), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert rc == 1 and "kind= one of" in err and "logsigma" in err
    assert not (tmp_path / "o").exists()


def test_a_method_failing_everywhere_exits_non_zero_unless_keep_going(ds, tmp_path, capsys):
    noisy_preds(ds, tmp_path / "p")
    bad = tmp_path / "small_conf"  # maps of the wrong size: the method raises on every frame
    bad.mkdir()
    for fid in FRAMES:
        np.save(bad / f"{fid}.npy", np.ones((10, 10), np.float32))
    args = ["run", "--dataset", "folder", "--root", str(ds), "--pred", f"net={tmp_path / 'p'}",
            "--methods", "da,precomputed", "--param", f"precomputed.root={bad}", "--reldepth", "none",
            "--no-plots", "--quiet"]
    rc, stdout, err = run_cli(args + ["--out", str(tmp_path / "a")], capsys)
    assert rc == 1 and "3 method result(s) failed" in err and "precomputed" in err and "10x10" in err
    assert "Table II" not in stdout  # the one useful line, not two tables first
    rc, stdout, err = run_cli(args + ["--out", str(tmp_path / "a"), "--keep-going"], capsys)
    assert rc == 0 and "Table II" in stdout
    meta = json.loads((tmp_path / "a" / "run.json").read_text())
    assert len(meta["failures"]) == 3


# ------------------------------------------------------------------ 7. flags with --config

def test_flags_with_config_override_or_are_refused(ds, tmp_path, capsys):
    noisy_preds(ds, tmp_path / "p")
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'methods = ["da", "mdd"]\nreldepth = "none"\n[[datasets]]\nname = "folder"\nroot = "{ds}"\n'
                   f'[[inputs]]\nname = "net"\ntype = "files"\nroot = "{tmp_path / "p"}"\n')
    out = tmp_path / "o"
    rc, _, err = run_cli(["run", "--config", str(cfg), "--frames", "f001", "--param", "da.radius=2",
                          "--out", str(out), "--no-plots", "--quiet"], capsys)
    assert rc == 0, err
    assert "--frames f001 overrides the config" in err and "--param da.radius overrides the config" in err
    meta = json.loads((out / "run.json").read_text())
    assert meta["frames"] == {"folder": ["f001"]} and meta["methods"]["da"]["params"]["radius"] == 2
    for flag in (["--pred", f"x={tmp_path / 'p'}"], ["--inputs", "sgbm"], ["--methods", "da"], ["--pred-scale", "32"]):
        rc, _, err = run_cli(["run", "--config", str(cfg), "--out", str(tmp_path / "r")] + flag, capsys)
        assert rc == 1 and flag[0] in err and "cannot be combined with --config" in err


# ------------------------------------------------------------------ 8. plugins that vanish

def test_a_broken_plugin_is_named_where_its_method_is_requested(ds, tmp_path, capsys, monkeypatch):
    from confbench.methods.base import METHODS

    monkeypatch.setitem(METHODS.plugin_errors, "my-conf", "ImportError: No module named 'torchvision'")
    rc, _, err = run_cli(["run", "--dataset", "folder", "--root", str(ds), "--inputs", "sgbm",
                          "--methods", "my-conf", "--out", str(tmp_path / "o")], capsys)
    assert rc == 1 and "unknown confidence method 'my-conf'" in err
    assert "'my-conf': ImportError: No module named 'torchvision'" in err


# ------------------------------------------------------------------ 9 and usability

def test_the_file_read_is_recorded_per_frame(ds, tmp_path, capsys):
    noisy_preds(ds, tmp_path / "p")
    rc, _, err = run_cli(["run", "--dataset", "folder", "--root", str(ds), "--pred", f"net={tmp_path / 'p'}",
                          "--out", str(tmp_path / "o")] + BASE, capsys)
    pf = pd.read_csv(tmp_path / "o" / "per_frame.csv")
    assert rc == 0, err
    assert list(pf[pf.frame == "f001"].input_file.unique()) == [f"{tmp_path.name}/p/f001.pfm"]


def test_kitti_is_detected_from_the_layout(tmp_path, capsys):
    from test_datasets import make_kitti2015

    make_kitti2015(tmp_path / "k15", ["000000_10", "000001_10"])
    rc, _, err = run_cli(["run", "--dataset", "kitti", "--root", str(tmp_path / "k15"), "--inputs", "bm",
                          "--out", str(tmp_path / "o")] + BASE, capsys)
    assert rc == 0, err
    assert "kitti2015 layout detected" in err
    meta = json.loads((tmp_path / "o" / "run.json").read_text())
    assert meta["config"]["datasets"][0]["name"] == "kitti2015" and meta["config"]["datasets"][0]["label"] == "kitti"


def test_inputs_none_workers_zero_and_out_in_a_file(ds, tmp_path, capsys):
    rc, _, err = run_cli(["run", "--dataset", "folder", "--root", str(ds), "--inputs", "none",
                          "--out", str(tmp_path / "o")] + BASE, capsys)
    assert rc == 1 and "no input disparity" in err
    rc, _, err = run_cli(["run", "--dataset", "folder", "--root", str(ds), "--inputs", "sgbm", "--workers", "0",
                          "--out", str(tmp_path / "o")] + BASE, capsys)
    assert rc == 1 and "--workers must be >= 1" in err
    f = tmp_path / "a_file"
    f.write_text("x")
    rc, _, err = run_cli(["run", "--dataset", "folder", "--root", str(ds), "--inputs", "sgbm",
                          "--out", str(f / "sub")] + BASE, capsys)
    assert rc == 1 and len(err.strip().splitlines()) == 1 and "results folder" in err and "Traceback" not in err


def test_pred_options_per_prediction(tmp_path):
    from confbench.cli import parse_pred

    s = parse_pred(f"RAFT={tmp_path}:fmt=npy:scale=1:negate")
    assert s["fmt"] == "npy" and s["scale"] == 1.0 and s["negate"] is True and s["root"] == str(tmp_path)
    from confbench.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown option 'scal=2'"):
        parse_pred(f"x={tmp_path}:fmt=png:scal=2")


def test_pred_right_feeds_left_right_methods_and_optional_inputs_are_recorded(ds, tmp_path, capsys):
    """--pred-right gives a files input its right view: lrc runs on it and ddcv-ref's left-right
    step is recorded per frame (optional_used); without it lrc is 'unavailable', said per method."""
    noisy_preds(ds, tmp_path / "L")
    noisy_preds(ds, tmp_path / "R", seed=3)
    args = ["run", "--dataset", "folder", "--root", str(ds), "--pred", f"net={tmp_path / 'L'}",
            "--methods", "lrc,ddcv-ref", "--reldepth", "simulated", "--no-plots", "--quiet"]
    rc, _, err = run_cli(args + ["--pred-right", f"net={tmp_path / 'R'}", "--out", str(tmp_path / "a")], capsys)
    assert rc == 0, err
    pf = pd.read_csv(tmp_path / "a" / "per_frame.csv", keep_default_na=False)
    assert set(pf[pf.method == "lrc"].status) == {"ok"}
    assert set(pf[pf.method == "ddcv-ref"].optional_used) == {"right_disparity"}
    rc, _, err = run_cli(args + ["--out", str(tmp_path / "b")], capsys)
    assert rc == 1 and "asked for by name could not run: lrc" in err  # named, so not running is a failure
    rc, _, err = run_cli(args + ["--out", str(tmp_path / "b"), "--keep-going"], capsys)
    pf = pd.read_csv(tmp_path / "b" / "per_frame.csv", keep_default_na=False)
    assert rc == 0 and set(pf[pf.method == "lrc"].status) == {"unavailable"}
    assert set(pf[pf.method == "ddcv-ref"].optional_used) == {""}
    assert "not run (accepted with --keep-going): lrc" in err and "needs 'right_disparity'" in err


def test_table3_does_not_time_maps_read_from_files_or_from_the_input_network():
    from confbench.report.tables import render_table3, table3_frame

    meta = {"methods": {"psmnet-peak": {"family": "other", "needs": ["aux:psmnet_peak", "disparity"]},
                        "sednet": {"family": "precomputed", "needs": ["disparity"]},
                        "da": {"family": "hand-crafted", "needs": ["disparity"]}},
            "method_order": ["psmnet-peak", "sednet", "da"], "machine": {}, "timing": {}}
    pf = pd.DataFrame([{"dataset": "k", "input": "psmnet", "frame": "f", "method": m, "family": f, "status": "ok",
                        "ms_per_mp": t, "height": 10, "width": 10}
                       for m, f, t in (("psmnet-peak", "other", 0.05), ("sednet", "precomputed", 0.01),
                                       ("da", "hand-crafted", 50.0))])
    df = table3_frame(meta, None, pf).set_index("method")
    assert df.loc["psmnet-peak", "untimed"] == "input network" and np.isnan(df.loc["psmnet-peak", "ms_per_mp"])
    assert df.loc["sednet", "untimed"] == "precomputed" and df.loc["da", "ms_per_mp"] == 50.0
    from confbench.metrics.protocol import get_protocol

    meta.update(protocol=get_protocol("default").to_dict(), protocol_text="p", config={"datasets": []})
    md = render_table3(meta, None, pf)["md"]
    rows = {line.split("|")[1].strip(): line for line in md.splitlines() if line.startswith("| ") and "---" not in line}
    bold = [k for k, v in rows.items() if "**" in v]
    assert len(bold) == 1 and "input network" in rows[[k for k in rows if "psmnet" in k.lower()][0]]
