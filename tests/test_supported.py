"""The supported Pythons and lowest dependency versions are what CI tests (issue #37).

pyproject.toml is the one source of truth: requires-python, the Python classifiers and each
dependency's lower bound. .ci/pythons must run a row for every supported Python and one with
the lowest Python and every dependency pinned at its bound (so a bound changed or added
without CI fails here); the README claims the same Pythons; an environment outside them is
refused at ``import confbench`` with one line and no traceback.
"""
import re
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

from confbench import _environment
from confbench._toml import tomllib

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
CI = runpy.run_path(str(ROOT / ".ci" / "pythons"), run_name="ci_pythons")


def _key(v):
    return tuple(int(p) for p in v.split("."))


def _supported():
    """The classifiers' Pythons, read here without the CI script's code."""
    return sorted(re.findall(r"^Programming Language :: Python :: (3\.\d+)$", "\n".join(PROJECT["classifiers"]),
                             flags=re.M), key=_key)


def test_requires_python_is_the_lowest_supported_python():
    pys = _supported()
    assert len(pys) >= 2 and PROJECT["requires-python"] == f">={pys[0]}"
    assert pys == [f"3.{m}" for m in range(_key(pys[0])[1], _key(pys[-1])[1] + 1)], "a gap in the supported Pythons"


def test_readme_claims_the_supported_pythons():
    pys = _supported()
    readme = (ROOT / "README.md").read_text()
    claims = re.findall(r"Python ≥ (3\.\d+) \(tested: (3\.\d+)–(3\.\d+)[,)]", readme)
    assert claims == [(pys[0], pys[0], pys[-1])], claims
    assert not re.search(r"Python ≥ (?!%s\b)3\.\d+" % re.escape(pys[0]), readme)


@pytest.mark.parametrize("main_python", _supported())
def test_ci_rows_cover_every_supported_python_and_the_minimums(main_python):
    rows = CI["rows"](PROJECT, main_python)
    newest = {py for name, py, pins in rows if pins is None}
    assert newest | {main_python} == set(_supported()) and main_python not in newest
    (name, py, pins), = [r for r in rows if r[2] is not None]
    assert py == PROJECT["requires-python"][2:] and name == f"{py}-minimum"
    want = []
    for dep in PROJECT["dependencies"]:
        m = re.fullmatch(r"([A-Za-z0-9_.-]+)>=([0-9.]+)(; python_version < '(3\.\d+)')?", dep)
        assert m, f"{dep!r}: a dependency is 'name>=V' (optionally ; python_version < '3.Y'), so CI pins V"
        if m.group(4) is None or _key(py) < _key(m.group(4)):
            want.append(f"{m.group(1)}=={m.group(2)}")
    assert pins == want


def test_a_dependency_without_a_lower_bound_stops_the_ci_script():
    with pytest.raises(SystemExit, match="must have exactly one '>=' lower bound"):
        CI["lower_bounds"]({"dependencies": ["numpy>=1.23", "tqdm"]})


def test_ci_runs_the_rows_after_the_suite():
    run = (ROOT / ".ci" / "run").read_text()
    assert run.index("python -m pytest -q") < run.index(".ci/pythons")


def test_this_environment_is_supported():
    assert _environment.problems() == []


def _fake_dist(tmp_path, requires_python=">=3.10", requires=()):
    """A folder holding confbench metadata that declares other requirements, to put first on
    sys.path (the package itself still imported from this checkout)."""
    info = tmp_path / "meta" / "confbench-0.1.0.dist-info"
    info.mkdir(parents=True)
    lines = ["Metadata-Version: 2.1", "Name: confbench", "Version: 0.1.0", f"Requires-Python: {requires_python}",
             "Classifier: Programming Language :: Python :: 3.10", *[f"Requires-Dist: {r}" for r in requires]]
    (info / "METADATA").write_text("\n".join(lines) + "\n")
    return info.parent


def _run(meta, code, tmp_path):
    env = {"PYTHONPATH": f"{meta}:{ROOT}", "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    return subprocess.run([sys.executable, *code], capture_output=True, text=True, env=env, cwd=tmp_path)


@pytest.mark.parametrize("code", [["-c", "import confbench"], ["-m", "confbench", "run"]])
def test_an_old_dependency_is_one_line_at_import(tmp_path, code):
    meta = _fake_dist(tmp_path, requires=["numba>=999", "tqdm>=1", "onnx>=1.14; extra == 'dev'",
                                          "tomli>=2.0; python_version < '3.0'"])
    import numba

    p = _run(meta, code, tmp_path)
    assert p.returncode == 1 and p.stdout == ""
    assert p.stderr == (f"confbench: error: confbench needs numba>=999 (installed: numba {numba.__version__}): "
                        f"pip install --upgrade 'numba>=999'\n")


def test_a_missing_dependency_and_an_old_python_are_one_line(tmp_path):
    meta = _fake_dist(tmp_path, requires=["no-such-dist-confbench>=1.0", "numba>=999"])
    p = _run(meta, ["-c", "import confbench"], tmp_path)
    assert p.returncode == 1 and p.stderr.count("\n") == 1 and "Traceback" not in p.stderr
    import numba

    assert p.stderr.endswith(f"confbench needs no-such-dist-confbench>=1.0, numba>=999 (installed: numba "
                             f"{numba.__version__}; not installed: no-such-dist-confbench): pip install --upgrade "
                             f"'no-such-dist-confbench>=1.0' 'numba>=999'\n")
    old = _fake_dist(tmp_path / "py", requires_python=">=3.99", requires=["numba>=999"])
    p = _run(old, ["-c", "import confbench"], tmp_path)
    here = ".".join(map(str, sys.version_info[:3]))
    assert p.returncode == 1 and p.stderr == (
        f"confbench: error: confbench needs Python >=3.99 (tested: 3.10); this is Python {here} "
        f"({sys.executable}): install confbench with a supported Python\n")


def test_an_unsupported_environment_is_an_import_error_to_python_callers(tmp_path):
    meta = _fake_dist(tmp_path, requires=["numba>=999"])
    p = _run(meta, ["-c", "try:\n import confbench\nexcept ImportError as e:\n print(type(e).__name__, 'caught')"],
             tmp_path)
    assert (p.returncode, p.stdout, p.stderr) == (0, "UnsupportedEnvironment caught\n", "")


def test_other_exceptions_keep_their_traceback():
    seen = []
    hook = _environment._one_line_hook(lambda *a: seen.append(a))
    err = ValueError("a bug")
    hook(ValueError, err, None)
    assert seen == [(ValueError, err, None)]
