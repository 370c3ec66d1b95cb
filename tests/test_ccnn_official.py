"""``ccnn-official``: numpy TF-checkpoint reader, `confbench models convert ccnn-official`, the method.

Reproduction of the official output PNGs needs ../shared/data/ccnn-official (skips without it);
the comparison with TensorFlow's own reader needs a Python with tensorflow
(``$CONFBENCH_TF_PYTHON``, /tmp/conv or /tmp/tfvenv; skips otherwise).
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import need_shared
from confbench.errors import FormatError, MissingInputError
from confbench.frame import Inputs
from confbench.methods import get_method, method_names


def _tf_python():
    env = os.environ.get("CONFBENCH_TF_PYTHON")
    cands = [env] if env else [sys.executable, "/tmp/conv/bin/python", "/tmp/tfvenv/bin/python"]
    for c in cands:
        if c and Path(c).exists() and subprocess.run([c, "-c", "import tensorflow"], capture_output=True,
                                                     env={**os.environ, "TF_CPP_MIN_LOG_LEVEL": "3"}).returncode == 0:
            return c
    pytest.skip("no Python with tensorflow (set CONFBENCH_TF_PYTHON)")


@pytest.fixture(scope="module")
def ckpt_dir():
    d = need_shared("ccnn-official", "checkpoint")
    if not (d / "CCNN.model-595140.index").exists():
        pytest.skip("official CCNN checkpoint not available")
    return d


@pytest.fixture
def model_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CONFBENCH_MODELS", str(tmp_path / "models"))
    return tmp_path / "models"


def test_reader_equals_tensorflow(ckpt_dir, tmp_path):
    from confbench.models.tfcheckpoint import read_checkpoint

    py = _tf_python()
    out = tmp_path / "tf.npz"
    code = ("import sys, numpy as np, tensorflow as tf; r = tf.train.load_checkpoint(sys.argv[1]); "
            "np.savez(sys.argv[2], **{k.replace('/', '|'): r.get_tensor(k) for k in r.get_variable_to_shape_map()})")
    r = subprocess.run([py, "-c", code, str(ckpt_dir / "CCNN.model-595140"), str(out)], capture_output=True,
                       text=True, env={**os.environ, "TF_CPP_MIN_LOG_LEVEL": "3", "CUDA_VISIBLE_DEVICES": ""})
    assert r.returncode == 0, r.stderr[-1500:]
    ref = {k.replace("|", "/"): v for k, v in np.load(out).items()}
    mine = read_checkpoint(ckpt_dir)
    assert sorted(mine) == sorted(ref) and len(ref) == 14
    for k in ref:
        assert mine[k].dtype == ref[k].dtype and np.array_equal(mine[k], ref[k]), k


def test_reader_errors(tmp_path):
    from confbench.models.tfcheckpoint import read_checkpoint

    (tmp_path / "x.index").write_bytes(b"\0" * 64)
    with pytest.raises(FormatError, match="x.index.*magic"):
        read_checkpoint(tmp_path / "x")
    with pytest.raises(FormatError, match="not found"):
        read_checkpoint(tmp_path / "nothing")
    (tmp_path / "y.index").write_bytes(b"\0" * 64)
    with pytest.raises(FormatError, match="2 checkpoint .index files"):
        read_checkpoint(tmp_path)


def test_missing_weights_are_a_clean_unavailable(model_cache):
    assert "ccnn-official" in method_names()
    m = get_method("ccnn-official")
    with pytest.raises(MissingInputError, match="confbench models convert ccnn-official --checkpoint"):
        m(Inputs(disparity=np.ones((12, 12), np.float32)))
    d = m.describe()
    assert d["model_missing"] is True and "models convert ccnn-official" in d["create"]


def test_convert_command_and_method_reproduce_official_pngs(ckpt_dir, model_cache):
    from confbench.cli import main

    base = ckpt_dir.parent
    assert main(["models", "convert", "ccnn-official", "--checkpoint", str(ckpt_dir)]) == 0
    onnx_path = model_cache / "ccnn-official.onnx"
    side = json.loads(onnx_path.with_suffix(".json").read_text())
    assert side["normalisation"] == "raw" and side["pad"] == 4 and side["iterations"] == 595140
    m = get_method("ccnn-official", threads=2)
    d = m.describe()
    assert d["model_sha256"] == side["sha256"] and "model cache" in d["model_path"] and "/" not in d["model_path"]
    diffs = []
    for p in sorted((base / "ad-census").glob("*.png")):
        disp = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        ref = cv2.imread(str(base / "ccnn-output" / p.name), cv2.IMREAD_UNCHANGED).astype(np.int64)
        conf = m(Inputs(disparity=disp.astype(np.float32)))
        assert conf.shape == disp.shape
        diffs.append(np.abs(np.floor(conf.astype(np.float64) * 65535).astype(np.int64) - ref).ravel())
    diff = np.concatenate(diffs)
    assert len(diffs) == 4 and diff.max() <= 1 and np.median(diff) == 0 and (diff == 0).mean() > 0.99


def test_checkpoint_param_converts_in_memory(ckpt_dir, model_cache):
    m = get_method("ccnn-official", checkpoint=str(ckpt_dir), threads=1)
    d = np.random.default_rng(0).uniform(0, 60, (20, 24)).astype(np.float32)
    c = m(Inputs(disparity=d))
    assert c.shape == d.shape and np.all((c >= 0) & (c <= 1))
    assert not (model_cache / "ccnn-official.onnx").exists()  # the cache is not written as a side effect
