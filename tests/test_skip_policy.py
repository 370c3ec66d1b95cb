"""CI reports every skip and fails on one whose reason is not an allowed one (issue #36): with
CONFBENCH_STRICT_SKIPS=1 (.ci/run sets it) a skip because a dev-extra package is missing fails the
run; a skip for torch (an optional extra .ci/run does not install) does not."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def _run(tmp_path: Path, reason: str) -> subprocess.CompletedProcess:
    shutil.copy(HERE / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "test_one.py").write_text(f"import pytest\n\n\ndef test_x():\n    pytest.skip({reason!r})\n")
    env = dict(os.environ, CONFBENCH_STRICT_SKIPS="1")
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", "0", "-p", "no:cacheprovider",
                           "--rootdir", str(tmp_path), "-c", os.devnull, str(tmp_path)],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)


@pytest.mark.parametrize("reason, allowed", [("onnx not installed (the dev extra)", False),
                                             ("unavailable runtime: torch is not installed by .ci/run", True)])
def test_a_skip_for_an_unlisted_reason_fails_ci(tmp_path, reason, allowed):
    r = _run(tmp_path, reason)
    assert ("NOT ALLOWED" in r.stdout) == (not allowed) and f": {reason}" in r.stdout, r.stdout[-2000:]
    assert (r.returncode == 0) == allowed, r.stdout[-2000:]
