"""``confbench train`` (issue #32): train a baseline on the user's frames, interrupt it, resume it,
export it into the model cache and evaluate it by name; its training frames are refused as
evaluation frames unless ``--allow-training-frames`` (said in run.json). Torch is the optional
``baselines`` extra: the training test needs it (skipped without it), the refusal without it is
one line. Every training here is a few dozen iterations on 72x104 frames (seconds)."""
import json
import os
import signal
import sys

import numpy as np
import pytest

from confbench.checksum import sha256_file
from confbench.cli import main as cli_main
from confbench.errors import ConfigError
from confbench.methods import METHODS
from confbench.training.schedules import OFFICIAL_CCNN_ITERATIONS, OFFICIAL_CCNN_LR_DROP, get_schedule

from synth import make_folder_dataset


def _lines(text):
    return [ln for ln in text.strip().splitlines() if ln.strip()]


@pytest.fixture
def forget_trained():
    """Trained methods registered by a test are dropped from the registry afterwards (another
    test's model cache does not have their file)."""
    yield
    for name in [n for n in METHODS._items if "@" in n]:
        METHODS._items.pop(name, None)
        METHODS._meta.pop(name, None)


def test_without_torch_the_command_says_what_to_install_in_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "torch", None)
    rc = cli_main(["train", "ccnn", "--dataset", "folder", "--root", str(tmp_path), "--frames", "f000",
                   "--input", "sgbm", "--name", "x"])
    err = capsys.readouterr().err
    assert rc == 1
    assert len(_lines(err)) == 1 and "confbench[baselines]" in err and err.startswith("confbench: error:"), err


def test_the_official_schedule_states_the_papers_numbers():
    s = get_schedule("ccnn", "official")
    assert (s.iterations, s.batch, s.optimizer, s.lr, s.lr_drop_at) == (595140, 64, "sgd", 0.003, 425100)
    assert OFFICIAL_CCNN_LR_DROP == OFFICIAL_CCNN_ITERATIONS * 10 // 14
    stopped = get_schedule("ccnn", "official", 1000)
    assert (stopped.iterations, stopped.lr_drop_at) == (1000, 425100) and stopped.same_as(s.to_dict())
    assert not get_schedule("ccnn", "quick").same_as(s.to_dict())
    with pytest.raises(ConfigError, match="--iterations"):
        get_schedule("otb", "official")
    with pytest.raises(ConfigError, match="--iterations"):
        get_schedule("sednet-head", "official")


def test_an_unknown_trained_name_is_one_line_naming_the_command(model_cache, capsys, forget_trained):
    rc = cli_main(["run", "--methods", "ccnn@nope", "--quiet", "--no-plots", "--out", str(model_cache.parent / "r")])
    err = capsys.readouterr().err
    assert rc == 1 and len(_lines(err)) == 1
    assert "confbench train ccnn --name nope" in err and str(model_cache) in err, err


def _interrupt_at(monkeypatch, n):
    """SIGINT to this process after the n-th optimiser step (the real signal path)."""
    import confbench.training.loop as loop

    real, calls = loop.step, {"n": n, "done": 0}

    def step(*a, **k):
        out = real(*a, **k)
        calls["done"] += 1
        if calls["done"] == calls["n"]:
            os.kill(os.getpid(), signal.SIGINT)
        return out

    monkeypatch.setattr(loop, "step", step)
    return calls


def test_train_interrupt_resume_export_and_run_by_name(tmp_path, model_cache, monkeypatch, capsys, forget_trained):
    pytest.importorskip("torch")
    pytest.importorskip("onnx")
    ds = make_folder_dataset(tmp_path / "ds", n=4)
    ckdir = tmp_path / "ck"
    train = ["train", "ccnn", "--dataset", "folder", "--root", str(ds), "--frames", "f000,f001", "--input", "sgbm",
             "--name", "mine", "--iterations", "24", "--out", str(ckdir), "--quiet"]
    calls = _interrupt_at(monkeypatch, 10)
    assert cli_main(train) == 130
    out = capsys.readouterr()
    assert "rerun the same command" in out.err and (ckdir / "ccnn@mine.pt").is_file()
    assert not (model_cache / "ccnn@mine.onnx").exists()  # interrupted: not exported
    from confbench.io.checkpoint import load_checkpoint

    assert load_checkpoint(ckdir / "ccnn@mine.pt")["train"]["iteration"] == 10
    calls.update(n=0, done=0)  # no more signals
    assert cli_main(train) == 0
    out = capsys.readouterr().out
    assert "resumed" in out and "iteration 10 of 24" in out and calls["done"] == 14  # continued, not restarted
    straight = [a if a != "mine" else "straight" for a in train]
    assert cli_main(straight) == 0  # the same training, never interrupted: the same weights
    a, b = (load_checkpoint(ckdir / f"ccnn@{n}.pt")["state"] for n in ("mine", "straight"))
    assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a), "resumed training differs"
    onnx = model_cache / "ccnn@mine.onnx"
    side = json.loads(onnx.with_suffix(".json").read_text())
    assert side["iterations"] == 24 and side["trained_on"] == ["folder/f000", "folder/f001"]
    assert side["sha256"] == sha256_file(onnx) and side["schedule"]["target_iterations"] == 595140

    run = ["run", "--dataset", "folder", "--root", str(ds), "--inputs", "sgbm", "--methods", "ccnn@mine",
           "--quiet", "--no-plots"]
    assert cli_main(run + ["--frames", "f002,f003", "--out", str(tmp_path / "r1")]) == 0
    meta = json.loads((tmp_path / "r1" / "run.json").read_text())
    rec = meta["methods"]["ccnn@mine"]
    assert rec["model_sha256"] == sha256_file(onnx) and rec["model_provenance"]["iterations"] == 24
    from confbench.report.columns import training, weights

    assert weights(meta, "ccnn@mine") == f"ccnn@mine.onnx sha256 {sha256_file(onnx)[:8]}"
    assert "24 iterations" in training(meta, "ccnn@mine")
    capsys.readouterr()

    assert cli_main(run + ["--frames", "f001,f002", "--out", str(tmp_path / "r2")]) == 1
    err = capsys.readouterr().err
    assert len(_lines(err)) == 1 and "--allow-training-frames" in err and "folder/f001" in err, err
    assert not (tmp_path / "r2" / "run.json").exists()

    assert cli_main(run + ["--frames", "f001,f002", "--out", str(tmp_path / "r4"), "--skip-training-frames"]) == 0
    meta4 = json.loads((tmp_path / "r4" / "run.json").read_text())
    assert meta4["frames"] == {"folder": ["f002"]}, meta4["frames"]
    assert any("--skip-training-frames" in n and "folder/f001" in n for n in meta4["notes"]), meta4["notes"]

    assert cli_main(run + ["--frames", "f001", "--out", str(tmp_path / "r3"), "--allow-training-frames"]) == 0
    meta3 = json.loads((tmp_path / "r3" / "run.json").read_text())
    assert any("--allow-training-frames" in n and "folder/f001" in n for n in meta3["notes"]), meta3["notes"]
    assert meta3["methods"]["ccnn@mine"]["evaluated_on_training_frames"] == ["folder/f001"]
    assert "SCORED ON 1 OF ITS TRAINING FRAMES" in training(meta3, "ccnn@mine")
    assert "SCORED ON" in (tmp_path / "r3" / "tables" / "table2.md").read_text()

    calls.update(done=0)
    longer = [a if a != "24" else "30" for a in train]
    assert cli_main(longer) == 0 and calls["done"] == 6  # a larger --iterations continues the schedule
    assert json.loads(onnx.with_suffix(".json").read_text())["iterations"] == 30
    capsys.readouterr()
    assert cli_main(longer + ["--schedule", "official"]) == 1
    err = capsys.readouterr().err
    assert len(_lines(err)) == 1 and "another schedule" in err and "--name" in err, err


def test_lgc_on_a_trained_ccnn_inherits_its_training_frames(tmp_path, model_cache, capsys, forget_trained):
    """LGC's frozen local CCNN saw the CCNN's frames: they are refused for the LGC too, in their own
    folder only (a ``folder`` dataset's ids are bound to its root)."""
    pytest.importorskip("torch")
    pytest.importorskip("onnx")
    small, big = make_folder_dataset(tmp_path / "small", n=2), make_folder_dataset(tmp_path / "big", n=2, shape=(128, 144))
    common = ["--input", "sgbm", "--out", str(tmp_path / "ck"), "--quiet"]
    assert cli_main(["train", "ccnn", "--dataset", "folder", "--root", str(small), "--frames", "f000",
                     "--name", "loc", "--iterations", "3"] + common) == 0
    assert cli_main(["train", "lgc", "--dataset", "folder", "--root", str(big), "--frames", "f000",
                     "--name", "g", "--iterations", "2", "--ccnn", "loc"] + common) == 0
    side = json.loads((model_cache / "lgc@g.json").read_text())
    assert side["stage_iterations"] == {"confnet": 1, "fusion": 1} and side["local_ccnn"]["name"] == "ccnn@loc"
    capsys.readouterr()
    run = ["run", "--dataset", "folder", "--inputs", "sgbm", "--methods", "lgc@g", "--quiet", "--no-plots"]
    assert cli_main(run + ["--root", str(small), "--frames", "f000", "--out", str(tmp_path / "r1")]) == 1
    assert "--allow-training-frames" in capsys.readouterr().err
    assert cli_main(run + ["--root", str(big), "--frames", "f001", "--out", str(tmp_path / "r2")]) == 0


def test_sednet_head_trains_on_the_inputs_stack_and_runs_by_name(tmp_path, model_cache, forget_trained):
    pytest.importorskip("torch")
    pytest.importorskip("onnx")
    ds = make_folder_dataset(tmp_path / "ds", n=3)
    assert cli_main(["train", "sednet-head", "--dataset", "folder", "--root", str(ds), "--frames", "f000,f001",
                     "--input", "sgbm", "--name", "h", "--iterations", "5", "--out", str(tmp_path / "ck"),
                     "--quiet"]) == 0
    onnx = model_cache / "sednet-head@h.onnx"
    assert json.loads(onnx.with_suffix(".json").read_text())["iterations"] == 5
    assert cli_main(["run", "--dataset", "folder", "--root", str(ds), "--frames", "f002", "--inputs", "sgbm",
                     "--methods", "sednet-head@h", "--quiet", "--no-plots", "--out", str(tmp_path / "r")]) == 0
    meta = json.loads((tmp_path / "r" / "run.json").read_text())
    assert meta["methods"]["sednet-head@h"]["model_sha256"] == sha256_file(onnx)
    assert "sednet-head@h" not in meta.get("not_run", {}) and not meta["failures"], meta["failures"]
