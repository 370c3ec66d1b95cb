"""SEDNet's own uncertainty bound from the command line (issue #33): `--pred SEDNet=DIR:log_sigma=DIR2`
adds the method `sednet` reading DIR2 for input SEDNet, and it fills the paper's SEDNet column."""
import json

import numpy as np
import pandas as pd
import pytest

from confbench.cli import main
from confbench.errors import ConfigError
from confbench.io.pfm import read_pfm, write_pfm
from synth import make_folder_dataset


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    base = tmp_path_factory.mktemp("sed")
    ds = make_folder_dataset(base / "ds", n=2)
    rng = np.random.default_rng(3)
    for d in ("pred", "logsig"):
        (base / d).mkdir()
    for g in sorted((ds / "gt").glob("*.pfm")):
        gt = read_pfm(g)
        err = np.abs(rng.standard_t(2, gt.shape)).astype(np.float32)
        write_pfm(base / "pred" / g.name, np.clip(np.nan_to_num(gt, nan=5.0) + err, 0.5, None))
        write_pfm(base / "logsig" / g.name, np.log(err + 0.05 + rng.random(gt.shape).astype(np.float32) * 0.1))
    return base, ds


def test_sigma_maps_bound_by_the_cli_fill_the_sednet_column(data, tmp_path, capsys):
    base, ds = data
    out = tmp_path / "run"
    assert main(["run", "--dataset", "folder", "--root", str(ds), "--pred", f"SEDNet={base / 'pred'}:log_sigma={base / 'logsig'}",
                 "--methods", "da", "--reldepth", "none", "--out", str(out), "--quiet", "--no-plots", "--warmup", "0"]) == 0
    printed = capsys.readouterr().out
    meta = json.loads((out / "run.json").read_text())
    rec = meta["methods"]["sednet"]
    assert rec["bound_input"] == "SEDNet" and rec["params"]["kind"] == "log_sigma"
    sm = pd.read_csv(out / "summary.csv")
    auc = float(sm.loc[(sm.method == "sednet") & (sm.input == "SEDNet"), "auc"].iloc[0])
    assert np.isfinite(auc) and auc < float(sm.loc[sm.method == "da", "auc"].iloc[0])  # the maps know the error
    row = next(line for line in printed.splitlines() if line.startswith("folder / SEDNet"))
    head = next(line for line in printed.splitlines() if line.startswith("dataset / input"))
    from confbench.report.tables import fmt_num

    assert head.split()[7] == "SEDNet" and row.split()[7].rstrip("*†") == fmt_num(auc), (head, row, auc)
    assert "SEDNet = sednet" in " ".join(printed.split())


def test_sigma_and_log_sigma_together_are_refused(data):
    from confbench.config.flags import parse_pred

    base, _ = data
    with pytest.raises(ConfigError, match="sigma= or log_sigma=, not both"):
        parse_pred(f"S={base / 'pred'}:sigma={base / 'logsig'}:log_sigma={base / 'logsig'}")
