"""Every flag allowed over ``--config`` replaces the file's value and says so: in
``RunConfig.overrides``, on the console and in run.json (issue #21)."""
import json

import pytest

from confbench.cli import build_parser, main
from confbench.config import config_from_args

from synth import make_folder_dataset


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("over"), n=2)


@pytest.fixture()
def config(ds, tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(f'methods = ["da", {{name = "precomputed", params = {{root = "{tmp_path}"}}}}]\n'
                 f'reldepth = {{type = "files", root = "{tmp_path}"}}\nprotocol = "default"\nout = "{tmp_path / "o"}"\n'
                 f'[timing]\nwarmup = 1\nrepeats = 1\n'
                 f'[[datasets]]\nname = "folder"\nroot = "{ds}"\n[[inputs]]\nname = "sgbm"\n')
    return p


def _cfg(config, *flags):
    return config_from_args(build_parser().parse_args(["run", "--config", str(config), *flags]))


# (flags, words the override must say, check of the new value)
CASES = [
    (["--protocol", "sednet"], "overrides the config's protocol default", lambda c: c.protocol == "sednet"),
    (["--pooling", "per-image"], "overrides the config's protocol", lambda c: c.protocol["pooling"] == "per-image"),
    (["--ties", "sort"], "overrides the config's protocol", lambda c: c.protocol["ties"] == "sort"),
    (["--mask", "noc"], "overrides the config's protocol", lambda c: c.protocol["mask"] == "noc"),
    (["--max-disp", "100"], "overrides the config's protocol", lambda c: c.protocol["max_disp"] == 100),
    (["--holes", "zero"], "overrides the config's protocol", lambda c: c.protocol["holes"] == "zero"),
    (["--density-steps", "10"], "overrides the config's protocol", lambda c: c.protocol["density_steps"] == 10),
    (["--metric", "bad3,d1"], "overrides the config's protocol", lambda c: c.protocol["metric"] == "bad"),
    (["--split", "training"], "--split training overrides the config", lambda c: c.datasets[0].split == "training"),
    (["--frames", "f001"], "--frames f001 overrides the config", lambda c: c.datasets[0].frames == ["f001"]),
    (["--limit", "1"], "--limit 1 overrides the config", lambda c: c.datasets[0].limit == 1),
    (["--skip-missing"], "--skip-missing overrides the config", lambda c: c.datasets[0].skip_missing),
    (["--reldepth", "none"], "--reldepth none overrides the config's prior", lambda c: c.reldepth == "none"),
    (["--reldepth-orientation", "farther"], "--reldepth-orientation farther overrides the config (closer)",
     lambda c: c.reldepth["orientation"] == "farther"),
    (["--param", "da.radius=2"], "--param da.radius overrides the config",
     lambda c: c.methods[0].params == {"radius": 2}),
    (["--bind", "precomputed=sgbm"], "--bind precomputed=sgbm overrides the config's binding",
     lambda c: c.methods[1].input == "sgbm"),
    (["--repeats", "3"], "--repeats overrides the config's repeats (1 -> 3)", lambda c: c.repeats == 3),
    (["--warmup", "0"], "--warmup overrides the config's warmup (1 -> 0)", lambda c: c.warmup == 0),
    (["--cache-dir", "/tmp/x-cache"], "--cache-dir overrides the config's cache_dir",
     lambda c: c.cache_dir == "/tmp/x-cache"),
    (["--no-sanity-check"], "--no-sanity-check overrides the config's sanity_check", lambda c: not c.sanity_check),
    (["--keep-going"], "--keep-going overrides the config's keep_going", lambda c: c.keep_going),
    (["--out", "/tmp/elsewhere"], "--out /tmp/elsewhere overrides the config's out", lambda c: True),
]


@pytest.mark.parametrize("flags, words, check", CASES, ids=[c[0][0] for c in CASES])
def test_each_allowed_override_is_applied_and_said(config, flags, words, check):
    cfg = _cfg(config, *flags)
    assert check(cfg)
    assert len(cfg.overrides) == 1 and words in cfg.overrides[0], cfg.overrides


def test_no_flag_no_override_and_flags_alone_are_not_overrides(config, ds):
    assert _cfg(config).overrides == []
    # the same values as the file: nothing is replaced, nothing is said
    assert _cfg(config, "--protocol", "default", "--repeats", "1").overrides == []
    cfg = config_from_args(build_parser().parse_args(["run", "--dataset", "folder", "--root", str(ds),
                                                      "--protocol", "sednet", "--repeats", "3"]))
    assert cfg.overrides == [] and cfg.protocol == "sednet"


def test_override_is_on_the_console_and_in_run_json(ds, tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'methods = ["da"]\nreldepth = "none"\nprotocol = "default"\n'
                   f'[[datasets]]\nname = "folder"\nroot = "{ds}"\n[[inputs]]\nname = "sgbm"\n')
    out = tmp_path / "run"
    rc = main(["run", "--config", str(cfg), "--protocol", "sednet", "--limit", "1", "--out", str(out),
               "--no-plots", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 0, err
    said = [l for l in err.splitlines() if l.startswith("confbench: override:")]
    assert len(said) == 2 and any("protocol \"sednet\"" in l or "protocol sednet" in l for l in said), err
    meta = json.loads((out / "run.json").read_text())
    assert meta["protocol"]["name"] == "sednet"
    assert any("overrides the config's protocol default" in o for o in meta["overrides"])
    assert any("--limit 1 overrides the config" in o for o in meta["overrides"])
    assert "overrides the config's protocol" in (out / "tables" / "table2.md").read_text()
