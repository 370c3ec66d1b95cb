"""The relative-depth model registry: entries, checksum-verified fetch, offline resolution, best provider."""
import hashlib
import json
from pathlib import Path

import pytest

from confbench.errors import ConfigError, FormatError, UnknownNameError
from confbench.models import registry as M
from confbench.reldepth.auto import best_offline_provider


@pytest.fixture
def served(tmp_path):
    """A 'remote' model file reachable through a file:// URL, registered as an entry."""
    src = tmp_path / "remote" / "tiny.onnx"
    src.parent.mkdir()
    payload = b"pretend model bytes " * 1000
    src.write_bytes(payload)
    sha = hashlib.sha256(payload).hexdigest()
    M.register_model({"name": "tiny-test", "type": "onnx", "url": src.as_uri(), "filename": "tiny-test.onnx",
                      "sha256": sha}, overwrite=True)
    yield src, sha, payload
    M.unregister_model("tiny-test")


def test_registry_entries_are_complete():
    doc = json.loads((Path(M.__file__).resolve().parent / "registry.json").read_text())
    names = [e["name"] for e in doc["models"]]
    assert names == ["depth-anything-v2-small", "pydnet++", "pydnet++-onnx"]
    for e in doc["models"]:
        for key in ("type", "url", "filename", "sha256", "licence", "input", "output", "description"):
            assert key in e, (e["name"], key)
        # downloadable, or made locally by a documented convert command (pydnet++-onnx)
        assert (e["url"] or "").startswith("https://") or e["convert"].startswith("confbench models convert ")
        assert e["type"] in ("onnx", "tflite")
        assert e["output"]["orientation"] in ("closer", "farther")
    da, pyd, pyd_onnx = doc["models"]
    assert pyd_onnx["input"] == pyd["input"] and pyd_onnx["output"] == pyd["output"]
    assert da["sha256"] is None  # not verifiable offline: fetch refuses without --sha256
    assert pyd["output"]["orientation"] == "farther" and pyd["input"]["size"] == [448, 640]
    assert len(pyd["sha256"]) == 64 and int(pyd["sha256"], 16) >= 0


def test_list_models_reports_local_presence(model_cache):
    rows = {r["name"]: r for r in M.list_models()}
    assert rows["pydnet++"]["local"] is None
    (model_cache / "pydnet++").mkdir()
    (model_cache / "pydnet++" / "optimized_pydnet++.tflite").write_bytes(b"x")
    rows = {r["name"]: r for r in M.list_models()}
    assert rows["pydnet++"]["local"].endswith("pydnet++/optimized_pydnet++.tflite")


def test_fetch_verifies_and_installs(model_cache, served):
    src, sha, payload = served
    path = M.fetch_model("tiny-test")
    assert path == model_cache / "tiny-test.onnx" and path.read_bytes() == payload
    assert M.resolve_model("tiny-test") == path
    src.write_bytes(b"changed")  # an existing verified file is reused, not downloaded again
    assert M.fetch_model("tiny-test") == path and path.read_bytes() == payload


def test_fetch_checksum_mismatch_removes_partial_file(model_cache, served):
    src, sha, payload = served
    src.write_bytes(payload + b"tampered")
    with pytest.raises(FormatError, match=r"sha256 .* expected " + sha):
        M.fetch_model("tiny-test")
    assert list(model_cache.iterdir()) == []  # neither the final file nor a .part remains
    with pytest.raises(ConfigError, match="differs from the registry"):
        M.fetch_model("tiny-test", sha256="0" * 64)


def test_fetch_refuses_unknown_checksum_unless_given(model_cache, served):
    src, sha, payload = served
    M.register_model({"name": "tiny-test", "type": "onnx", "url": src.as_uri(), "filename": "t.onnx",
                      "sha256": None}, overwrite=True)
    with pytest.raises(ConfigError, match="no verified sha256.*--sha256"):
        M.fetch_model("tiny-test")
    assert M.fetch_model("tiny-test", sha256=sha).read_bytes() == payload
    with pytest.raises(ConfigError, match="no verified sha256"):
        M.fetch_model("depth-anything-v2-small")  # never downloads an unverified file


def test_fetch_download_failure_is_clean(model_cache, tmp_path):
    M.register_model({"name": "gone", "type": "onnx", "url": (tmp_path / "missing.onnx").as_uri(),
                      "filename": "gone.onnx", "sha256": "a" * 64}, overwrite=True)
    try:
        with pytest.raises(ConfigError, match="download from .* failed"):
            M.fetch_model("gone")
        assert list(model_cache.iterdir()) == []
    finally:
        M.unregister_model("gone")


def test_resolve_model_offline(model_cache, tmp_path):
    f = tmp_path / "my.onnx"
    f.write_bytes(b"x")
    assert M.resolve_model(str(f)) == f
    with pytest.raises(ConfigError, match="confbench models fetch pydnet\\+\\+"):
        M.resolve_model("pydnet++")
    with pytest.raises(ConfigError, match="does not exist"):
        M.resolve_model(str(tmp_path / "nope.tflite"))
    with pytest.raises(UnknownNameError, match="pydnet"):
        M.resolve_model("pydnet")
    (model_cache / "optimized_pydnet++.tflite").write_bytes(b"x")
    assert M.resolve_model("pydnet++") == model_cache / "optimized_pydnet++.tflite"


def test_best_offline_provider(model_cache, tmp_path, monkeypatch):
    best = best_offline_provider()
    assert best["type"] == "simulated" and "SIMULATED" in best["why"]
    (model_cache / "depth-anything-v2-small.onnx").write_bytes(b"x")
    best = best_offline_provider()
    assert best == {"type": "onnx", "model": "depth-anything-v2-small", "why": best["why"]}
    f = tmp_path / "other.tflite"
    f.write_bytes(b"x")
    monkeypatch.setenv("CONFBENCH_RELDEPTH_MODEL", str(f))
    assert best_offline_provider()["type"] == "tflite"
    monkeypatch.setenv("CONFBENCH_RELDEPTH_MODEL", str(tmp_path / "missing.onnx"))
    with pytest.raises(ConfigError):  # an explicit setting never falls back silently
        best_offline_provider()


def test_make_reldepth_auto_and_registry_defaults(model_cache):
    from confbench.reldepth import make_reldepth

    p = make_reldepth("auto")
    assert p.simulated and "simulated" in p.name
    with pytest.raises(ConfigError, match="not in the local model cache"):
        make_reldepth("depth-anything-v2-small")
