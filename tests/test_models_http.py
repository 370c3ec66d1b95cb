"""`confbench models` list / fetch against a real HTTP server on 127.0.0.1 (issue #22): a verified
download, a sha256 mismatch and an interrupted download (the server closes the connection half-way)
each leave the model cache in a clean state. Loopback only; every request is bounded."""
import hashlib
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from confbench.cli import main
from confbench.models import registry as M

PAYLOAD = bytes(range(256)) * 600       # 150 kB of "model"
SHA = hashlib.sha256(PAYLOAD).hexdigest()


class _Handler(BaseHTTPRequestHandler):
    def log_message(self, *a):  # quiet
        pass

    def do_GET(self):  # noqa: N802
        body = PAYLOAD
        if self.path == "/tampered.onnx":
            body = PAYLOAD[:-1] + b"X"
        if self.path == "/missing.onnx":
            self.send_error(404)
            return
        self.send_response(200)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if self.path == "/interrupted.onnx":
            self.wfile.write(body[: len(body) // 2])
            self.wfile.flush()
            self.close_connection = True
            return
        self.wfile.write(body)


@pytest.fixture
def server():
    srv = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    t = threading.Thread(target=srv.serve_forever, daemon=True)
    t.start()
    yield f"http://127.0.0.1:{srv.server_address[1]}"
    srv.shutdown()
    srv.server_close()
    t.join()


@pytest.fixture
def entry(server):
    names = []

    def register(path, sha=SHA):
        name = f"http-test-{len(names)}"
        M.register_model({"name": name, "type": "onnx", "url": server + path, "filename": f"{name}.onnx",
                          "sha256": sha, "licence": "test"}, overwrite=True)
        names.append(name)
        return name

    yield register
    for n in names:
        M.unregister_model(n)


def test_fetch_downloads_verifies_and_lists(model_cache, entry, capsys):
    name = entry("/model.onnx")
    assert main(["models"]) == 0
    listing = capsys.readouterr().out
    assert name in listing and "not downloaded" in listing.split(name, 1)[1].splitlines()[0]
    assert main(["models", "fetch", name]) == 0
    path = capsys.readouterr().out.strip().splitlines()[-1]
    assert path.endswith(f"{name}.onnx")
    assert (model_cache / f"{name}.onnx").read_bytes() == PAYLOAD
    assert sorted(p.name for p in model_cache.iterdir()) == [f"{name}.onnx"]   # no .part left
    assert M.resolve_model(name) == model_cache / f"{name}.onnx"


def test_fetch_sha256_mismatch_is_refused_and_leaves_nothing(model_cache, entry, capsys):
    name = entry("/tampered.onnx")
    assert main(["models", "fetch", name]) == 1
    err = capsys.readouterr().err
    assert "sha256" in err and SHA in err and len(err.strip().splitlines()) == 1, err
    assert list(model_cache.iterdir()) == []


def test_interrupted_download_is_a_clean_error_and_a_retry_works(model_cache, entry, server, capsys):
    name = entry("/interrupted.onnx")
    assert main(["models", "fetch", name]) == 1
    err = capsys.readouterr().err
    assert err.startswith("confbench: error:") and len(err.strip().splitlines()) == 1, err
    assert list(model_cache.iterdir()) == []          # neither a truncated model nor a .part
    M.register_model({**M.get_entry(name), "url": server + "/model.onnx"}, overwrite=True)  # the server recovers
    assert main(["models", "fetch", name]) == 0
    capsys.readouterr()
    assert [p.name for p in model_cache.iterdir()] == [f"{name}.onnx"]
    assert (model_cache / f"{name}.onnx").read_bytes() == PAYLOAD


def test_http_error_is_a_clean_error(model_cache, entry, capsys):
    name = entry("/missing.onnx")
    assert main(["models", "fetch", name]) == 1
    err = capsys.readouterr().err
    assert "404" in err or "download" in err, err
    assert list(model_cache.iterdir()) == []
