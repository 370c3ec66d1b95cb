"""Official CCNN checkpoint -> ONNX (baselines/convert_ccnn_tf.py) reproduces the official outputs.

Needs ../shared/data/ccnn-official and a Python with tensorflow: ``$CONFBENCH_TF_PYTHON``
(e.g. a separate venv: ``python -m venv VENV && VENV/bin/pip install tensorflow-cpu==2.21.0 numpy onnx``),
else the current interpreter if it imports tensorflow. Skips otherwise, on purpose: tensorflow
(~600 MB) is not installed by .ci/run; what TensorFlow reads from the checkpoint is covered in CI by
the golden record tests/golden/ccnn_tf (test_ccnn_official.py::test_reader_equals_tensorflow), and the
package's own numpy converter reproduces the official PNGs there.
"""
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from confbench.frame import Inputs
from confbench.methods import get_method

from conftest import ROOT, need_shared


def _tf_python():
    env = os.environ.get("CONFBENCH_TF_PYTHON")
    if env:
        if not Path(env).exists():
            pytest.skip(f"CONFBENCH_TF_PYTHON={env} does not exist")
        return env
    if importlib.util.find_spec("tensorflow") is not None:
        return sys.executable
    pytest.skip("unavailable runtime: tensorflow is not installed in CI (~600 MB; set CONFBENCH_TF_PYTHON to "
                "a Python with tensorflow); TensorFlow's reading of the checkpoint is covered by tests/golden/ccnn_tf")


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    base = need_shared("ccnn-official")
    ckpt = base / "checkpoint" / "CCNN.model-595140"
    if not ckpt.with_suffix(".model-595140.index").exists():
        pytest.skip("official CCNN checkpoint not available")
    py = _tf_python()
    out = tmp_path_factory.mktemp("ccnn") / "ccnn_official.onnx"
    r = subprocess.run([py, str(ROOT / "baselines" / "convert_ccnn_tf.py"), str(ckpt), str(out)],
                       capture_output=True, text=True,
                       env={**os.environ, "TF_CPP_MIN_LOG_LEVEL": "3", "CUDA_VISIBLE_DEVICES": ""})
    if r.returncode != 0 and "No module named 'tensorflow'" in r.stderr:
        pytest.skip(f"{py} has no tensorflow")
    assert r.returncode == 0, r.stderr[-2000:]
    return base, out


def test_converted_ccnn_reproduces_official_pngs(converted):
    base, model = converted
    m = get_method("ccnn", model=str(model), normalisation="raw", threads=2)
    d = m.describe()
    assert d["model_provenance"]["normalisation"] == "raw" and d["model_provenance"]["pad"] == 4
    diffs = []
    for p in sorted((base / "ad-census").glob("*.png")):
        disp = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        ref = cv2.imread(str(base / "ccnn-output" / p.name), cv2.IMREAD_UNCHANGED)
        assert disp.dtype == np.uint8 and ref.dtype == np.uint16
        ref = ref.astype(np.int64)
        conf = m(Inputs(disparity=disp.astype(np.float32)))
        mine = np.floor(conf.astype(np.float64) * 65535).astype(np.int64)  # truncation to uint16
        diffs.append(np.abs(mine - ref).ravel())
    diff = np.concatenate(diffs)
    assert len(diffs) == 4
    assert diff.max() <= 1, diff.max()
    assert np.median(diff) == 0
    assert (diff == 0).mean() > 0.99
    # the shipped normalisation would be wrong for these weights: /255 must NOT reproduce them
    wrong = get_method("ccnn", model=str(model), normalisation="div255", threads=2)
    p = sorted((base / "ad-census").glob("*.png"))[0]
    disp = cv2.imread(str(p), cv2.IMREAD_UNCHANGED).astype(np.float32)
    ref = cv2.imread(str(base / "ccnn-output" / p.name), cv2.IMREAD_UNCHANGED).astype(np.int64)
    bad = np.abs(np.floor(wrong(Inputs(disparity=disp)).astype(np.float64) * 65535) - ref)
    assert np.median(bad) > 100
