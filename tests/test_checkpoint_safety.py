"""No file a user hands confbench runs code when read (issue #38).

A ``.pth`` whose pickle would create a file when loaded (``io.open(target, "w")``) is handed to
every converter and loader: each refuses with one line naming the file, the object and
``--trust-checkpoint``, and the target file does not exist afterwards; with the flag the file is
loaded (the target is created) and the command records it. The torch-free reader is tested
without torch (files built with ``pickle`` / ``zipfile`` only, torch hidden), the torch loaders
with ``pytest.importorskip("torch")``. Known layouts load without trust and to the same numbers.
"""
import argparse
import ast
import json
import sys

import numpy as np
import pytest

from confbench.cli import main as cli_main
from confbench.errors import ConfigError, FormatError, UnsafeFileError
from confbench.io.checkpoint import load_checkpoint
from confbench.io.torchfile import read_torch_file

from conftest import SHARED_MODELS
from helpers.kitti_list import write_kitti_list
from helpers.torchzip import write_malicious, write_torch_zip

PSMNET = SHARED_MODELS / "psmnet-kitti2015" / "pretrained_model_KITTI2015.tar"


@pytest.fixture
def no_torch(monkeypatch):
    """torch cannot be imported (as on CI): ``sys.modules["torch"] = None``."""
    monkeypatch.setitem(sys.modules, "torch", None)


def _one_refusal_line(err: str, path, wanted: str = "io.open") -> None:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert str(path) in lines[0] and wanted in lines[0] and "--trust-checkpoint" in lines[0], lines[0]


def _maps(n=3, H=8, W=10, seed=0):
    return np.random.default_rng(seed).normal(size=(n, H, W)).astype(np.float32)


# --------------------------------------------------------------------------- without torch

@pytest.mark.parametrize("container", ["zip", "pickle"])
def test_torch_free_reader_refuses_before_the_file_is_created(tmp_path, no_torch, container):
    evil, target = tmp_path / "evil.pth", tmp_path / "CREATED"
    write_malicious(evil, target, container)
    for backend in ("numpy", "auto"):
        with pytest.raises(UnsafeFileError) as ei:
            load_checkpoint(evil, backend=backend)
        assert ei.value.wanted == "io.open"
        _one_refusal_line(str(ei.value), evil)
    assert not target.exists()


@pytest.mark.parametrize("container", ["zip", "pickle"])
def test_installed_convert_sednet_refuses_without_torch(tmp_path, no_torch, capsys, container):
    evil, target = tmp_path / "evil.pth", tmp_path / "CREATED"
    write_malicious(evil, target, container)
    write_kitti_list(tmp_path, 1, 5, 7)
    rc = cli_main(["models", "convert", "sednet", str(evil), "--list", str(tmp_path / "list.txt"),
                   "--out", str(tmp_path / "unc")])
    assert rc == 1
    _one_refusal_line(capsys.readouterr().err, evil)
    assert not target.exists() and not (tmp_path / "unc").exists()


def test_trust_without_torch_says_torch_is_needed_and_runs_nothing(tmp_path, no_torch, capsys):
    evil, target = tmp_path / "evil.pth", tmp_path / "CREATED"
    write_malicious(evil, target, "pickle")
    write_kitti_list(tmp_path, 1, 5, 7)
    rc = cli_main(["models", "convert", "sednet", str(evil), "--list", str(tmp_path / "list.txt"),
                   "--out", str(tmp_path / "unc"), "--trust-checkpoint"])
    err = capsys.readouterr().err
    assert rc == 1 and "needs torch" in err and "pip install torch" in err
    assert not target.exists()


def test_installed_convert_sednet_without_torch_writes_the_maps(tmp_path, no_torch, capsys):
    """A test_outputs file in torch's zip layout (built without torch): the installed command
    unbatches it in test-list order, removes the KITTI padding and records how it was read."""
    h, w, H, W = 5, 7, 8, 10
    maps = _maps(3, H, W)
    write_torch_zip(tmp_path / "t.pth", {"disp_est": [maps[:2] + 10, maps[2:] + 10],
                                         "uncert_est": [maps[:2], maps[2:]]})
    write_kitti_list(tmp_path, 3, h, w)
    rc = cli_main(["models", "convert", "sednet", str(tmp_path / "t.pth"), "--list", str(tmp_path / "list.txt"),
                   "--datapath", str(tmp_path / "data"), "--out", str(tmp_path / "unc"),
                   "--disp-out", str(tmp_path / "disp")])
    assert rc == 0 and capsys.readouterr().out.strip() == str(tmp_path / "unc")
    for i in range(3):
        np.testing.assert_array_equal(np.load(tmp_path / "unc" / f"00000{i}_10.npy"), maps[i, H - h:, :w])
        np.testing.assert_array_equal(np.load(tmp_path / "disp" / f"00000{i}_10.npy"), maps[i, H - h:, :w] + 10)
    rec = json.loads((tmp_path / "unc" / "sednet_outputs.json").read_text())
    assert rec["frames"] == 3 and rec["source"]["trusted"] is False and rec["source"]["file"] == "t.pth"


def test_convert_sednet_needs_its_test_list(tmp_path):
    write_torch_zip(tmp_path / "t.pth", {"uncert_est": [_maps(1)]})
    with pytest.raises(ConfigError, match="--list"):
        from confbench.models.convert import convert_sednet
        convert_sednet(tmp_path / "t.pth", None)


def test_reader_checks_views_and_refuses_state_on_its_stand_ins(tmp_path):
    write_torch_zip(tmp_path / "view.pth", {"u": [_maps(1)]}, stride=[80, 100, 1])  # row stride past the storage
    with pytest.raises(FormatError, match="reaches element"):
        read_torch_file(tmp_path / "view.pth")
    from helpers.torchzip import _tensor, _zip

    a = _maps(1)
    _zip(tmp_path / "short.pth", b"\x80\x02" + _tensor("0", a) + b".", [("0", a.tobytes()[:8])])
    with pytest.raises(FormatError, match="holds 8 bytes"):
        read_torch_file(tmp_path / "short.pth")
    _zip(tmp_path / "build.pth", b"\x80\x02ctorch\nFloatStorage\n}b.")   # BUILD on a storage type
    with pytest.raises(FormatError, match="set the state"):
        read_torch_file(tmp_path / "build.pth")
    (tmp_path / "forged.pth").write_bytes(b"\x80\x05\x96" + (1 << 40).to_bytes(8, "little") + b"x.")
    with pytest.raises(FormatError, match="bytearray8"):   # a 1 TiB bytearray announced: never allocated
        read_torch_file(tmp_path / "forged.pth")
    (tmp_path / "junk.pth").write_bytes(b"not a torch file")
    with pytest.raises(FormatError, match="not a readable torch file"):
        read_torch_file(tmp_path / "junk.pth")


# --------------------------------------------------------------------------- with torch

def _torch():
    return pytest.importorskip("torch", reason=(
        "unavailable runtime: torch (the [baselines] extra, several hundred MB) is not installed by .ci/run; "
        "without it the torch-free reader's refusals and the installed sednet conversion are covered above "
        "(test_torch_free_reader_refuses_before_the_file_is_created, test_installed_convert_sednet_*); the "
        "baselines' loaders need torch to run at all"))


def _evil_torch(torch, tmp_path, container):
    """``container``: "zip" / "legacy" (written by torch.save) or "pickle" (a plain pickle)."""
    evil, target = tmp_path / f"evil-{container}.pth", tmp_path / "CREATED"
    if container == "pickle":
        write_malicious(evil, target, "pickle")
    else:
        from helpers.torchzip import _CreatesFile

        torch.save({"uncert_est": [_CreatesFile(target)], "state": {}}, evil,
                   _use_new_zipfile_serialization=container == "zip")
    return evil, target


def _run(loader, evil, tmp_path):
    """Hand ``evil`` to one converter / loader's command line; returns its exit status."""
    write_kitti_list(tmp_path, 1, 5, 7)
    lst, out = str(tmp_path / "list.txt"), str(tmp_path / "out")
    if loader == "sednet-module":
        from baselines.sednet_pth_to_npy import main
        return main([str(evil), lst, "--out", out])
    if loader == "sednet-installed":
        return cli_main(["models", "convert", "sednet", str(evil), "--list", lst, "--out", out])
    if loader in ("psmnet", "psmnet-bias"):
        from baselines.psmnet import main
        return main(["--checkpoint", str(evil), "--out", str(tmp_path / "p.onnx")]
                    + (["--bias-kitti", str(tmp_path)] if loader == "psmnet-bias" else []))
    if loader == "export":
        from baselines.export import main
        return main(["ccnn", "--checkpoint", str(evil), "--out", str(tmp_path / "c.onnx")])
    if loader in ("train-resume", "train-ccnn"):
        from baselines.train import main
        args = ["--out", str(evil), "--minutes", "0.01"] if loader == "train-resume" else \
            ["--out", str(tmp_path / "new.pt"), "--ccnn", str(evil), "--minutes", "0.01"]
        return main(["ccnn" if loader == "train-resume" else "lgc"] + args)
    from baselines.sednet_head import main
    if loader == "sednet-head-train":
        return main(["train", "--ckpt", str(evil), "--minutes", "0"])
    return main(["export", "--ckpt", str(evil), "--out", str(tmp_path / "h.onnx")])


LOADERS = ["sednet-module", "sednet-installed", "psmnet", "psmnet-bias", "export", "train-resume", "train-ccnn",
           "sednet-head-train", "sednet-head-export"]


@pytest.mark.parametrize("container", ["zip", "legacy", "pickle"])
@pytest.mark.parametrize("loader", LOADERS)
def test_every_loader_refuses_a_file_that_runs_code(tmp_path, capsys, loader, container):
    torch = _torch()
    evil, target = _evil_torch(torch, tmp_path, container)
    assert _run(loader, evil, tmp_path) == 1
    _one_refusal_line(capsys.readouterr().err, evil)
    assert not target.exists()
    assert not any((tmp_path / n).exists() for n in ("out", "p.onnx", "c.onnx", "h.onnx", "new.pt"))


@pytest.mark.parametrize("container", ["zip", "legacy", "pickle"])
def test_trust_flag_loads_the_file_it_names(tmp_path, container):
    torch = _torch()
    evil, target = _evil_torch(torch, tmp_path, container)
    for backend in ("torch", "numpy", "auto"):
        with pytest.raises(UnsafeFileError):
            load_checkpoint(evil, backend=backend)
    assert not target.exists()
    if container == "pickle":             # the pickle runs, then torch finds no torch file in it
        with pytest.raises(FormatError, match="could not read it"):
            load_checkpoint(evil, trust=True)
    else:
        assert "uncert_est" in load_checkpoint(evil, trust=True)
    assert target.exists()                # torch.load(weights_only=False) ran the pickle


def _with_namespace(torch, path, obj):
    """A benign checkpoint that still needs a global torch refuses by default (argparse.Namespace)."""
    torch.save({**obj, "args": argparse.Namespace(lr=1e-3)}, path)
    return path


def test_sednet_outputs_trusted_through_both_commands_are_recorded(tmp_path, capsys):
    torch = _torch()
    from baselines.sednet_pth_to_npy import main

    maps = _maps(2, 5, 7)
    f = _with_namespace(torch, tmp_path / "t.pth", {"uncert_est": [torch.from_numpy(maps)]})
    write_kitti_list(tmp_path, 2, 5, 7)
    lst = str(tmp_path / "list.txt")
    runs = {"module": lambda out, *t: main([str(f), lst, "--out", str(out), *t]),
            "installed": lambda out, *t: cli_main(["models", "convert", "sednet", str(f), "--list", lst,
                                                   "--out", str(out), *t])}
    for name, run in runs.items():
        assert run(tmp_path / f"{name}-refused") == 1
        _one_refusal_line(capsys.readouterr().err, f, "argparse.Namespace")
        assert run(tmp_path / name, "--trust-checkpoint") == 0
        rec = json.loads((tmp_path / name / "sednet_outputs.json").read_text())
        assert rec["source"]["trusted"] is True and "trusted" in rec["source"]["loaded"]
        np.testing.assert_array_equal(np.load(tmp_path / name / "000001_10.npy"), maps[1])


def test_psmnet_export_train_and_sednet_head_trusted_are_recorded(tmp_path, capsys):
    torch = _torch()
    import onnx  # noqa: F401  (the dev extra: a missing onnx fails, never skips)
    from baselines import export, psmnet, sednet_head, train
    from baselines.models import CCNN

    net = psmnet.PSMNet()
    f = _with_namespace(torch, tmp_path / "psm.tar", {"state_dict": net.state_dict()})
    with pytest.raises(UnsafeFileError, match="argparse.Namespace"):
        psmnet.load_psmnet(f)
    loaded = psmnet.load_psmnet(f, trust=True)
    assert all(torch.equal(a, b) for a, b in zip(loaded.state_dict().values(), net.state_dict().values()))
    (tmp_path / "p.onnx").write_bytes(b"stand-in")
    assert psmnet.write_sidecar(tmp_path / "p.onnx", f, ["disparity"], trust=True)["weights"]["trusted"] is True

    m = CCNN()
    ck = {"state": m.state_dict(), "opts": {"main": torch.optim.Adam(m.parameters()).state_dict()},
          "train": {"iteration": 3, "elapsed_s": 60.0, "losses": [], "stage_iters": {}},
          "meta": {"frames": ["a/b"], "sgbm": {}, "ndisp": {"a/b": 64}}}
    f = _with_namespace(torch, tmp_path / "ccnn.pt", ck)
    assert export.main(["ccnn", "--checkpoint", str(f), "--out", str(tmp_path / "c.onnx")]) == 1
    assert export.main(["ccnn", "--checkpoint", str(f), "--out", str(tmp_path / "c.onnx"), "--trust-checkpoint"]) == 0
    assert json.loads((tmp_path / "c.json").read_text())["checkpoint_trusted"] is True
    assert train.main(["ccnn", "--out", str(f), "--minutes", "0.01"]) == 1
    assert train.main(["ccnn", "--out", str(f), "--minutes", "0.01", "--trust-checkpoint"]) == 0
    assert "resumed" in capsys.readouterr().out   # budget already reached: loaded, nothing trained

    head = sednet_head.build_model()
    ck = {"model": head.state_dict(), "state": {"iteration": 1},
          "config": {"maxdisp": 192, "input": "sgbm", "frames": [], "lr": 1e-3, "pixels": 8}}
    f = _with_namespace(torch, tmp_path / "head.pt", ck)
    assert sednet_head.main(["export", "--ckpt", str(f), "--out", str(tmp_path / "h.onnx")]) == 1
    assert sednet_head.main(["export", "--ckpt", str(f), "--out", str(tmp_path / "h.onnx"), "--trust-checkpoint"]) == 0
    assert json.loads((tmp_path / "h.json").read_text())["checkpoint_trusted"] is True


def test_known_layouts_load_without_trust_to_the_same_numbers(tmp_path):
    """The helper's zip and torch.save's files read by torch (weights only) and by the torch-free
    reader give the same values; so does the authors' PSMNet checkpoint (legacy container)."""
    torch = _torch()
    maps = _maps(3)
    write_torch_zip(tmp_path / "h.pth", {"uncert_est": [maps[:2], maps[2:]]})
    by_torch = torch.load(tmp_path / "h.pth", weights_only=True)["uncert_est"]
    np.testing.assert_array_equal(torch.cat(by_torch).numpy(), maps)
    for legacy in (False, True):
        torch.save({"sd": {"w": torch.arange(12.).reshape(3, 4).t(), "b": torch.ones(2, dtype=torch.int64)}},
                   tmp_path / "s.pth", _use_new_zipfile_serialization=not legacy)
        a, b = load_checkpoint(tmp_path / "s.pth", backend="numpy"), load_checkpoint(tmp_path / "s.pth", backend="torch")
        for k in ("w", "b"):
            assert a["sd"][k].dtype == b["sd"][k].numpy().dtype
            np.testing.assert_array_equal(a["sd"][k], b["sd"][k].numpy())
    if not PSMNET.is_file():
        pytest.skip(f"the PSMNet checkpoint is not here: {PSMNET}")
    from baselines.psmnet import CHECKPOINT_SHA256
    from confbench.checksum import sha256_file

    assert sha256_file(PSMNET) == CHECKPOINT_SHA256
    a = load_checkpoint(PSMNET, backend="numpy")["state_dict"]
    b = load_checkpoint(PSMNET, backend="torch")["state_dict"]
    assert list(a) == list(b) and len(a) > 400
    for k in b:
        np.testing.assert_array_equal(a[k], b[k].numpy(), err_msg=k)


# --------------------------------------------------------------------------- every reader parses

#: where a call that can run a file's code may appear, and why it is safe there
ALLOWED_CALLS = {
    ("torch.load", "confbench/io/checkpoint.py"): "the one loader: weights_only=True after the allow-list scan, "
                                                  "weights_only=False only with --trust-checkpoint",
    ("pickle.Unpickler", "confbench/io/torchfile.py"): "subclassed with an allow-list find_class",
    ("pickle.loads", "confbench/run/driver.py"): "round-trips the process's own method objects (picklable?)",
    ("pickle.load", "confbench/isolation.py"): "the replies of confbench's own child process running a "
                                               "crash-isolated method (never a file a user hands in)",
}
UNSAFE = {"torch.load", "pickle.load", "pickle.loads", "pickle.Unpickler", "yaml.load", "yaml.unsafe_load",
          "marshal.load", "marshal.loads", "shelve.open", "dill.load", "dill.loads", "joblib.load", "eval", "exec",
          "register_custom_ops_library"}


def _calls(path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Name):
                yield f.id, node
            elif isinstance(f, ast.Attribute):
                yield (f"{f.value.id}.{f.attr}" if isinstance(f.value, ast.Name) else f"<expr>.{f.attr}"), node
        elif isinstance(node, ast.ClassDef):
            for b in node.bases:
                if isinstance(b, ast.Attribute) and isinstance(b.value, ast.Name):
                    yield f"{b.value.id}.{b.attr}", node


def test_no_reader_unpickles_evaluates_or_loads_numpy_pickles():
    """Source scan of confbench/, baselines/ and benchmarks/: the calls that could run a file's code
    appear only where :data:`ALLOWED_CALLS` says, and no ``np.load`` turns ``allow_pickle`` on."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    found, pickled_numpy = set(), []
    for top in ("confbench", "baselines", "benchmarks"):
        for p in sorted((root / top).rglob("*.py")):
            rel = p.relative_to(root).as_posix()
            for name, node in _calls(p):
                if name in UNSAFE or name.endswith(".register_custom_ops_library"):
                    found.add((name, rel))
                if name in ("np.load", "numpy.load"):
                    for kw in node.keywords:
                        if kw.arg == "allow_pickle" and not (isinstance(kw.value, ast.Constant) and kw.value.value is False):
                            pickled_numpy.append(f"{rel}:{node.lineno}")
    assert found <= set(ALLOWED_CALLS), sorted(found - set(ALLOWED_CALLS))
    assert set(ALLOWED_CALLS) <= found, f"stale entries: {sorted(set(ALLOWED_CALLS) - found)}"
    assert not pickled_numpy, pickled_numpy


def test_psmnet_checkpoint_through_the_safe_loader_gives_the_committed_golden():
    """The authors' checkpoint, read by load_psmnet (now through load_checkpoint, weights only),
    predicts the committed torch golden (tests/golden/psmnet_torch) with both align_corners."""
    _torch()
    if not PSMNET.is_file():
        pytest.skip(f"the PSMNet checkpoint is not here: {PSMNET}")
    from pathlib import Path

    from baselines.psmnet import load_psmnet, predict_torch

    g = np.load(Path(__file__).resolve().parent / "golden" / "psmnet_torch" / "golden.npz")
    for align_corners, key in ((True, "torch_disparity"), (False, "wrong_disparity")):
        d = predict_torch(load_psmnet(PSMNET, align_corners=align_corners), g["left"], g["right"], threads=1)
        np.testing.assert_allclose(d, g[key], atol=1e-4, rtol=0, err_msg=key)


@pytest.mark.parametrize("container", ["zip", "pickle"])
def test_mutated_files_give_confbench_errors_only(tmp_path, container):
    """confbench.io's contract for bad bytes: 300 byte-flipped / truncated copies of a valid file
    (zip: the helper's; pickle: a protocol-2 pickle of plain data) are read or refused with a
    FormatError (UnsafeFileError included), never another exception, and never run anything."""
    import pickle

    src = tmp_path / "ok.pth"
    if container == "zip":
        write_torch_zip(src, {"uncert_est": [_maps(2, 4, 5)], "disp_est": [_maps(1, 4, 5)]})
    else:
        src.write_bytes(pickle.dumps({"a": [1, 2.5, "x", (3, b"y")]}, protocol=2))
    raw, rng = src.read_bytes(), np.random.default_rng(0)
    for i in range(300):
        b = bytearray(raw)
        for j in rng.integers(0, len(b), rng.integers(1, 6)):
            b[j] = int(rng.integers(0, 256))
        if i % 5 == 0:
            b = b[: int(rng.integers(1, len(b)))]
        p = tmp_path / f"m{i}.pth"
        p.write_bytes(bytes(b))
        try:
            read_torch_file(p)
        except FormatError:
            pass


def test_every_element_type_reads_as_torch_reads_it_or_says_torch_is_needed(tmp_path):
    """Typed storages (float16/32/64, ints, bool, complex, bfloat16 -> float32 exactly) and the
    untyped storage + dtype layout of torch 2 (uint16/32): the torch-free reader equals torch's
    weights-only load; float8 (no NumPy type) is a one-line FormatError without torch, read with it."""
    torch = _torch()
    x = torch.randn(3, 4, generator=torch.Generator().manual_seed(0))
    obj = {"f16": x.half(), "f64": x.double().t(), "i8": (x * 9).to(torch.int8), "b": x > 0,
           "c64": torch.complex(x, -x), "bf16": x.bfloat16().t(), "u16": (x.abs() * 99).to(torch.uint16),
           "u32": (x.abs() * 99).to(torch.uint32)[1:]}
    torch.save(obj, tmp_path / "t.pth")
    a, b = load_checkpoint(tmp_path / "t.pth", backend="numpy"), load_checkpoint(tmp_path / "t.pth", backend="torch")
    for k in obj:
        ref = b[k].float().numpy() if k == "bf16" else b[k].numpy()
        assert a[k].dtype == ref.dtype and a[k].shape == ref.shape, k
        np.testing.assert_array_equal(a[k], ref, err_msg=k)
    torch.save({"f8": torch.zeros(2, dtype=torch.float8_e4m3fn)}, tmp_path / "f8.pth")
    with pytest.raises(FormatError, match="float8_e4m3fn has no NumPy equivalent; install torch"):
        load_checkpoint(tmp_path / "f8.pth", backend="numpy")
    assert load_checkpoint(tmp_path / "f8.pth", backend="torch")["f8"].dtype == torch.float8_e4m3fn


@pytest.mark.parametrize("which", ["resume", "local ccnn"])
def test_confbench_train_refuses_a_malicious_checkpoint_before_it_runs(tmp_path, which, capsys):
    """The installed `confbench train` reads its resume checkpoint (and LGC's local CCNN) through
    the safe loader: a file whose pickle would create a file is refused in one line, nothing created."""
    pytest.importorskip("torch", reason="unavailable runtime: torch (the [baselines] extra) is not installed by "
                                        ".ci/run; the torch-free reader's refusal is tested above")
    from synth import make_folder_dataset

    ds = make_folder_dataset(tmp_path / "ds", n=2)
    ck = tmp_path / "ck"
    ck.mkdir()
    target = tmp_path / "CREATED"
    model, extra = ("ccnn", []) if which == "resume" else ("lgc", ["--ccnn", "bad"])
    evil = ck / (f"ccnn@{'mine' if which == 'resume' else 'bad'}.pt")
    write_malicious(evil, target, "zip")
    rc = cli_main(["train", model, "--dataset", "folder", "--root", str(ds), "--frames", "f000", "--input", "sgbm",
                   "--name", "mine", "--iterations", "2", "--out", str(ck), "--quiet", *extra])
    err = capsys.readouterr().err
    assert rc == 1 and not target.exists(), err
    _one_refusal_line(err, evil)
