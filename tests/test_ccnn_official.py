"""``ccnn-official``: numpy TF-checkpoint reader, `confbench models convert ccnn-official`, the method.

Reproduction of the official output PNGs needs ../shared/data/ccnn-official (skips without it).
The reader is compared with TensorFlow's own reader through a golden record of what
``tf.train.load_checkpoint`` returned (tests/golden/ccnn_tf: dtype, shape, sha256 of every tensor;
benchmarks/reference_checks/make_ccnn_tf_golden.py regenerates it): no tensorflow in the suite.
"""
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import need_shared
from confbench.errors import FormatError, MissingInputError
from confbench.frame import Inputs
from confbench.methods import get_method, method_names


GOLD_TF = Path(__file__).resolve().parent / "golden" / "ccnn_tf"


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


def test_reader_equals_tensorflow(ckpt_dir):
    """Bit for bit what TensorFlow's reader returned (golden: dtype, shape, sha256 per tensor)."""
    import hashlib

    from confbench.models.tfcheckpoint import read_checkpoint

    prov = (GOLD_TF / "PROVENANCE.md").read_text()
    assert "tensorflow 2." in prov and "tf.train.load_checkpoint" in prov
    for f in ckpt_dir.glob("CCNN.model-595140.*"):   # the golden is of these very files
        assert hashlib.sha256(f.read_bytes()).hexdigest() in prov, f.name
    ref = json.loads((GOLD_TF / "tensors.json").read_text())
    mine = read_checkpoint(ckpt_dir)
    assert sorted(mine) == sorted(ref) and len(ref) == 14
    for k, r in ref.items():
        a = mine[k]
        assert str(a.dtype) == r["dtype"] and list(a.shape) == r["shape"], k
        assert hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest() == r["sha256"], k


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
