"""Resume recomputes exactly what the data it read says (README, "The results folder"; issue #22).

Each test runs `confbench run` twice into one folder through the CLI, changing one thing in
between (the GT, a mask, an image, a confidence file, a prior file, a model's bytes, the protocol,
confbench's version, a lost pixel file, `--force`), and checks which (method, frame) evaluations
the second run performed (a spy on the method calls) and the reason line the README documents
("1 task(s) to compute (1 method results): 1 GT file changed").
"""
import re
import shutil
import sys

import cv2
import numpy as np
import pytest

from confbench.cli import main
from confbench.io.pfm import read_pfm, write_pfm

from synth import make_folder_dataset


@pytest.fixture(scope="module")
def base_ds(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("resume"), n=2)


@pytest.fixture
def ds(base_ds, tmp_path):
    """A private copy: the tests change files in it."""
    return Path_copy(base_ds, tmp_path / "ds")


def Path_copy(src, dst):
    shutil.copytree(src, dst)
    return dst


def _run(ds, out, capsys, method_calls, *extra, methods="da"):
    method_calls.clear()
    method_calls.frames.clear()
    rc = main(["run", "--dataset", "folder", "--root", str(ds), "--inputs", "sgbm", "--methods", methods,
               "--no-plots", "--out", str(out), *extra])
    err = capsys.readouterr().err
    assert rc == 0, err
    done = {(m, f) for m, f in method_calls.frames}
    line = next((ln for ln in err.splitlines() if "task(s) to compute" in ln), "")
    return done, line


def _assert_recomputed(done, line, expected, reason, n_tasks):
    assert done == expected, (done, line)
    if reason is not None:
        assert re.search(rf"^{n_tasks} task\(s\) to compute .*: {n_tasks} {re.escape(reason)}", line), line




def _bump_pfm(p, dy=5, dx=5, by=1.0):
    g = read_pfm(p)
    g[dy, dx] = np.nan_to_num(g[dy, dx], nan=10.0) + by
    write_pfm(p, g)


R = ("--reldepth", "none")


def test_unchanged_rerun_computes_nothing(ds, tmp_path, capsys, method_calls):
    out = tmp_path / "o"
    first, _ = _run(ds, out, capsys, method_calls, *R)
    assert first == {("da", "f000"), ("da", "f001")}
    again, line = _run(ds, out, capsys, method_calls, *R)
    assert again == set() and line == ""


def test_gt_change_recomputes_that_frame(ds, tmp_path, capsys, method_calls):
    out = tmp_path / "o"
    _run(ds, out, capsys, method_calls, *R)
    _bump_pfm(ds / "gt" / "f001.pfm")
    _assert_recomputed(*_run(ds, out, capsys, method_calls, *R), {("da", "f001")}, "GT file changed", 1)


def test_mask_change_recomputes_that_frame(ds, tmp_path, capsys, method_calls):
    out = tmp_path / "o"
    _run(ds, out, capsys, method_calls, *R, "--mask", "noc")
    m = cv2.imread(str(ds / "noc" / "f000.png"), cv2.IMREAD_UNCHANGED)
    m[:4, :4] = 255 - m[:4, :4]
    cv2.imwrite(str(ds / "noc" / "f000.png"), m)
    _assert_recomputed(*_run(ds, out, capsys, method_calls, *R, "--mask", "noc"), {("da", "f000")},
                       "frame files (images / masks) changed", 1)


def test_image_change_recomputes_that_frame(ds, tmp_path, capsys, method_calls):
    out = tmp_path / "o"
    _run(ds, out, capsys, method_calls, *R)
    im = cv2.imread(str(ds / "left" / "f001.png"))
    im[10:14, 10:14] = 255 - im[10:14, 10:14]
    cv2.imwrite(str(ds / "left" / "f001.png"), im)
    done, line = _run(ds, out, capsys, method_calls, *R)
    assert done == {("da", "f001")}, (done, line)
    assert line.startswith("1 task(s) to compute"), line


def test_confidence_file_change_recomputes_that_frame(ds, tmp_path, capsys, method_calls):
    _case_confidence_file_change_recomputes_that_frame(ds, tmp_path, capsys, method_calls)


def _case_confidence_file_change_recomputes_that_frame(ds, tmp_path, capsys, method_calls):
    conf = tmp_path / "conf"
    conf.mkdir()
    rng = np.random.default_rng(0)
    for f in ("f000", "f001"):
        np.save(conf / f"{f}.npy", rng.random((72, 104)).astype(np.float32))
    out = tmp_path / "o"
    args = (*R, "--param", f"precomputed.root={conf}", "--bind", "precomputed=sgbm")
    first, _ = _run(ds, out, capsys, method_calls, *args, methods="da,precomputed")
    assert ("precomputed", "f000") in first
    np.save(conf / "f000.npy", rng.random((72, 104)).astype(np.float32))
    done, line = _run(ds, out, capsys, method_calls, *args, methods="da,precomputed")
    _assert_recomputed(done, line, {("precomputed", "f000")}, None, 1)
    assert line.startswith("1 task(s) to compute"), line
    return line


def test_confidence_file_change_says_why(ds, tmp_path, capsys, method_calls):
    line = _case_confidence_file_change_recomputes_that_frame(ds, tmp_path, capsys, method_calls)
    assert "1 confidence file changed" in line, line


def test_prior_file_change_recomputes_that_frame(ds, tmp_path, capsys, method_calls):
    prior = tmp_path / "prior"
    prior.mkdir()
    for f in ("f000", "f001"):
        g = read_pfm(ds / "gt" / f"{f}.pfm")
        np.save(prior / f"{f}.npy", np.nan_to_num(g, nan=float(np.nanmean(g))).astype(np.float32))
    out = tmp_path / "o"
    args = ("--reldepth", f"files:{prior}")
    first, _ = _run(ds, out, capsys, method_calls, *args, methods="da,ddcv")
    assert {("ddcv", "f000"), ("ddcv", "f001")} <= first
    p = np.load(prior / "f001.npy")
    p[:20] *= 0.5
    np.save(prior / "f001.npy", p)
    done, line = _run(ds, out, capsys, method_calls, *args, methods="da,ddcv")
    assert done == {("ddcv", "f001")}, (done, line)
    assert re.search(r"^1 task\(s\) to compute .*relative-depth prior changed", line), line


def test_model_checksum_change_recomputes_the_method(ds, tmp_path, capsys, method_calls):
    import onnx
    from onnx import numpy_helper

    from confbench.methods import onnx_models as om

    model = tmp_path / "mine.onnx"
    shutil.copy(om.default_model_path("ccnn"), model)
    out = tmp_path / "o"
    args = (*R, "--param", f"ccnn.model={model}")
    _run(ds, out, capsys, method_calls, *args, methods="da,ccnn")
    m = onnx.load(str(model))      # other weights, same graph: the file's checksum changes
    init = m.graph.initializer[-1]
    init.CopyFrom(numpy_helper.from_array(numpy_helper.to_array(init) + np.float32(0.5), init.name))
    onnx.save(m, str(model))
    done, line = _run(ds, out, capsys, method_calls, *args, methods="da,ccnn")
    assert done == {("ccnn", "f000"), ("ccnn", "f001")}, (done, line)
    assert "method parameters or weights changed" in line, line


def test_protocol_change_recomputes_everything(ds, tmp_path, capsys, method_calls):
    _case_protocol_change_recomputes_everything(ds, tmp_path, capsys, method_calls)


def _case_protocol_change_recomputes_everything(ds, tmp_path, capsys, method_calls):
    out = tmp_path / "o"
    _run(ds, out, capsys, method_calls, *R)
    done, line = _run(ds, out, capsys, method_calls, *R, "--protocol", "sednet")
    _assert_recomputed(done, line, {("da", "f000"), ("da", "f001")}, None, 2)
    return line


def test_protocol_change_says_why(ds, tmp_path, capsys, method_calls):
    line = _case_protocol_change_recomputes_everything(ds, tmp_path, capsys, method_calls)
    assert re.search(r"^2 task\(s\) to compute .*: 2 protocol changed", line), line


def test_version_change_recomputes_everything(ds, tmp_path, capsys, method_calls, monkeypatch):
    _case_version_change_recomputes_everything(ds, tmp_path, capsys, method_calls, monkeypatch)


def _case_version_change_recomputes_everything(ds, tmp_path, capsys, method_calls, monkeypatch):
    out = tmp_path / "o"
    _run(ds, out, capsys, method_calls, *R)
    for name, mod in list(sys.modules.items()):   # wherever the version was imported
        if (name == "confbench" or name.startswith("confbench.")) and isinstance(getattr(mod, "__version__", None), str):
            monkeypatch.setattr(mod, "__version__", mod.__version__ + ".post-test")
    done, line = _run(ds, out, capsys, method_calls, *R)
    _assert_recomputed(done, line, {("da", "f000"), ("da", "f001")}, None, 2)
    return line


def test_version_change_says_why(ds, tmp_path, capsys, method_calls, monkeypatch):
    line = _case_version_change_recomputes_everything(ds, tmp_path, capsys, method_calls, monkeypatch)
    assert re.search(r"^2 task\(s\) to compute .*: 2 confbench version changed", line), line


def test_force_recomputes_everything(ds, tmp_path, capsys, method_calls):
    out = tmp_path / "o"
    _run(ds, out, capsys, method_calls, *R)
    done, _ = _run(ds, out, capsys, method_calls, *R, "--force")
    assert done == {("da", "f000"), ("da", "f001")}


def test_lost_pixel_file_recomputes_that_task(ds, tmp_path, capsys, method_calls):
    out = tmp_path / "o"
    _run(ds, out, capsys, method_calls, *R)
    pixels = [p for p in (out / "tasks").rglob("*.npz") if "f000" in p.as_posix() and "da" in p.name]
    assert len(pixels) == 1, pixels
    pixels[0].unlink()
    done, line = _run(ds, out, capsys, method_calls, *R)
    assert done == {("da", "f000")}, (done, line)
    assert pixels[0].exists()
