"""TOML run configurations: environment variables, relative paths, clear errors naming the file and key."""
from pathlib import Path

import pytest

from confbench.config import load_config
from confbench.errors import ConfigError


def write(tmp_path, text) -> Path:
    p = tmp_path / "run.toml"
    p.write_text(text)
    return p


def test_full_config(tmp_path, monkeypatch):
    monkeypatch.setenv("CB_DATA", "/data/x")
    p = write(tmp_path, '''
protocol = "sednet"
methods = ["ddcv", {name = "ddcv", label = "ddcv-s3", params = {sigma = 3}}]
reldepth = {type = "files", root = "priors", orientation = "farther"}
[[datasets]]
name = "kitti2015"
root = "${CB_DATA}/kitti2015"
inputs = ["sgbm"]
[[datasets]]
name = "folder"
root = "./local"
layout = {left = "l/{id}.png", gt = "g/{id}.pfm"}
[[inputs]]
name = "sgbm"
[[inputs]]
name = "mine"
type = "files"
root = "preds/mine"
datasets = ["folder"]
[timing]
repeats = 3
''')
    cfg = load_config(p)
    assert cfg.protocol == "sednet" and cfg.repeats == 3
    assert cfg.datasets[0].root == "/data/x/kitti2015" and cfg.datasets[0].inputs == ["sgbm"]
    assert cfg.datasets[1].root == str((tmp_path / "local").resolve())
    assert cfg.datasets[1].options["layout"]["left"] == "l/{id}.png"
    assert cfg.inputs[1]["root"] == str((tmp_path / "preds/mine").resolve())
    assert cfg.reldepth["root"] == "priors" or cfg.reldepth["root"].endswith("priors")
    assert [m.key for m in cfg.methods] == ["ddcv", "ddcv-s3"] and cfg.methods[1].params == {"sigma": 3}
    # the fingerprint ignores out/timing, but not the methods
    fp = cfg.fingerprint()
    cfg.repeats = 9
    assert cfg.fingerprint() == fp
    cfg.methods = cfg.methods[:1]
    assert cfg.fingerprint() != fp


@pytest.mark.parametrize("text, match", [
    ('datasets = []', "no \\[\\[datasets\\]\\]"),
    ('[[datasets]]\nroot = "x"', "datasets\\[0\\] has no 'name'"),
    ('methodz = ["ddcv"]\n[[datasets]]\nname = "sample"', "unknown top-level keys \\['methodz'\\]"),
    ('[[datasets]]\nname = "sample"\nroot = "${CB_UNSET_VAR_XYZ}/a"', "CB_UNSET_VAR_XYZ is not set"),
    ('[[datasets]\nname = "sample"', "invalid TOML"),
    ('methods = [{name = "ddcv", sigma = 3}]\n[[datasets]]\nname = "sample"', "unknown keys \\['sigma'\\]"),
])
def test_config_errors_name_file_and_key(tmp_path, text, match):
    p = write(tmp_path, text)
    with pytest.raises(ConfigError, match=match) as ei:
        load_config(p)
    assert str(p) in str(ei.value)


def test_missing_config_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.toml")
