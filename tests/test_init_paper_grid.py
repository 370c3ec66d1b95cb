"""`confbench init` writes the paper's grid as a config (issue #33); with the shared samples' paths
filled in (KITTI 2015; the other datasets are not in ../shared) and stand-in predictions of the four
networks (SGBM with noise: the networks' outputs are not in ../shared), the run fills every column
the data allows: CCNN (official weights), LGC, OTB, SEDNet (its sigma maps bound to SEDNet's
predictions) and DDCV, on every input."""
import re
import subprocess
import sys

import cv2
import numpy as np
import pandas as pd
import pytest

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

from confbench.cli import main
from confbench.commands.init import NETWORKS, template
from confbench.io.pfm import write_pfm
from conftest import need_shared

FRAME = "000005_10"


def test_the_template_is_valid_toml_with_the_grid():
    d = tomllib.loads(template())
    assert [x["name"] for x in d["datasets"]] == ["kitti2012", "kitti2015", "middlebury", "eth3d"]
    assert [x["name"] for x in d["inputs"]] == list(NETWORKS)
    assert {"name": "sednet", "input": "SEDNet"}.items() <= d["methods"][-1].items()


def test_init_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "p.toml"
    assert main(["init", "--out", str(out)]) == 0 and out.read_text() == template()
    assert main(["init", "--out", str(out)]) == 1
    assert "exists; pass --force" in capsys.readouterr().err


@pytest.mark.slow
def test_the_paper_grid_on_the_shared_kitti_frame(tmp_path, capsys, monkeypatch):
    kitti = need_shared("kitti2015")
    ckpt = need_shared("ccnn-official", "checkpoint")
    data, preds = tmp_path / "data", tmp_path / "preds"
    data.mkdir()
    (data / "kitti2015").symlink_to(kitti)
    from confbench.inputs.matchers import compute_matcher

    left = cv2.imread(str(kitti / "training" / "image_2" / f"{FRAME}.png"))[..., ::-1]
    right = cv2.imread(str(kitti / "training" / "image_3" / f"{FRAME}.png"))[..., ::-1]
    base = compute_matcher("sgbm", left, right, 192, with_right=False, with_stack=False).disparity
    rng = np.random.default_rng(0)
    for i, net in enumerate(NETWORKS):
        d = np.clip(np.nan_to_num(base, nan=1.0) + rng.normal(0, 0.2 * (i + 1), base.shape), 0.5, None)
        (preds / net / "kitti2015").mkdir(parents=True)
        write_pfm(preds / net / "kitti2015" / f"{FRAME}.pfm", d.astype(np.float32))
        if net == "SEDNet":
            (preds / "SEDNet-sigma" / "kitti2015").mkdir(parents=True)
            np.save(preds / "SEDNet-sigma" / "kitti2015" / f"{FRAME}.npy",
                    np.log(np.abs(d - np.nan_to_num(base, nan=1.0)) + 0.1).astype(np.float32))
    text = template()
    blocks = re.split(r"(?=\n\[\[datasets\]\])", text)
    text = "".join(b for b in blocks if 'name = "kitti2015"' in b or not b.lstrip().startswith("[[datasets]]"))
    cfg = tmp_path / "paper.toml"
    cfg.write_text(text)
    assert subprocess.run([sys.executable, "-m", "confbench", "models", "convert", "ccnn-official", "--checkpoint",
                           str(ckpt)], capture_output=True).returncode == 0
    monkeypatch.setenv("CONFBENCH_DATA", str(data))
    monkeypatch.setenv("CONFBENCH_PREDS", str(preds))
    monkeypatch.setenv("CONFBENCH_PRIOR", str(tmp_path / "none.onnx"))
    out = tmp_path / "run"
    assert main(["run", "--config", str(cfg), "--frames", FRAME, "--reldepth", "simulated", "--repeats", "1",
                 "--warmup", "0", "--out", str(out), "--quiet", "--no-plots"]) == 0, capsys.readouterr().err
    md = (out / "tables" / "table2.md").read_text()
    from confbench.report.paper_table import paper_table
    from confbench.results import read_results

    meta, _, sm, _ = read_results(out)
    t = paper_table(meta, sm)
    assert t["headers"][3:8] == ["CCNN", "LGC", "OTB", "SEDNet", "DDCV"]
    rows = {r[1].split()[0]: r for r in t["rows"]}
    assert sorted(rows) == sorted(NETWORKS)
    for net, r in rows.items():   # every paper column filled on every input, SEDNet's on SEDNet's only
        assert all(c != "-" for c in r[3:6] + [r[7]]), (net, r)
        assert (r[6] != "-") == (net == "SEDNet"), (net, r)
    assert "ccnn-official" in md or "CCNN (official weights)" in md
    assert set(pd.read_csv(out / "summary.csv").input) == set(NETWORKS)
