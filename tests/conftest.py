"""Shared test fixtures: where ../shared lives (tests that need it skip without it)."""
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("CONFBENCH_SHARED", ROOT.parent / "shared"))
SHARED_DATA = SHARED / "data"
SHARED_MODELS = SHARED / "models"


def need_shared(*parts) -> Path:
    """Return ``SHARED_DATA/parts`` or skip the test when it is absent."""
    p = SHARED_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"shared data not available: {p}")
    return p


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data not available")
    return SHARED_DATA


@pytest.fixture(scope="session", autouse=True)
def _isolated_caches(tmp_path_factory):
    """No test writes into (or reads from) the developer's ~/.cache/confbench or model folders:
    the package's own variable points its cache (generated sample, model cache) at a temporary
    folder; a model named by the environment is not picked up. The xdist workers of one run
    share that folder (the sample is generated once, DDCV's dispatch measured once: with
    numba's cache cold each worker's measurement took about a minute); the package's own
    locks and atomic renames make that sharing safe, as for a user's pool of processes."""
    mp = pytest.MonkeyPatch()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = tmp_path_factory.getbasetemp().parent / "confbench-cache"
        base.mkdir(exist_ok=True)
    else:
        base = tmp_path_factory.mktemp("confbench-cache")
    mp.setenv("CONFBENCH_CACHE", str(base))
    mp.delenv("CONFBENCH_MODELS", raising=False)
    mp.delenv("CONFBENCH_RELDEPTH_MODEL", raising=False)
    yield base
    mp.undo()


@pytest.fixture
def model_cache(tmp_path, monkeypatch) -> Path:
    """An empty model cache (``CONFBENCH_MODELS``) and no configured relative-depth model."""
    cache = tmp_path / "models"
    cache.mkdir()
    monkeypatch.setenv("CONFBENCH_MODELS", str(cache))
    monkeypatch.delenv("CONFBENCH_RELDEPTH_MODEL", raising=False)
    return cache


@pytest.fixture
def method_calls(monkeypatch):
    """Records every confidence-method evaluation in this process: a refusal "before any work"
    is checked as "no method ran" (no wall-clock limit)."""
    from confbench.methods.base import ConfidenceMethod

    class Calls(list):
        frames = None  # (method, frame id) of each call

    calls = Calls()
    calls.frames = []
    orig = ConfidenceMethod.__call__

    def spy(self, inputs, *a, **k):
        calls.append(self.name)
        calls.frames.append((self.name, getattr(inputs, "frame_id", None)))
        return orig(self, inputs, *a, **k)

    monkeypatch.setattr(ConfidenceMethod, "__call__", spy)
    return calls


@pytest.fixture(autouse=True)
def _registries_restored():
    """Whatever a test registers (methods, datasets, inputs, priors) is gone after it: no test
    depends on another's registrations or on the order the tests run in."""
    from confbench.datasets.base import DATASETS
    from confbench.inputs.base import INPUTS
    from confbench.methods.base import METHODS
    from confbench.reldepth.base import RELDEPTH

    regs = (METHODS, DATASETS, INPUTS, RELDEPTH)
    for r in regs:
        r.load()  # built-ins and installed plugins belong to the snapshot
    snap = [(r, dict(r._items), dict(r._meta), r._plugins_loaded, dict(r.plugin_errors)) for r in regs]
    yield
    for r, items, meta, loaded, errors in snap:
        for name in list(r._items):
            obj = r._items[name]
            mod = getattr(obj, "module", None) or getattr(obj, "__module__", "") or ""
            if name not in items and not mod.startswith("confbench."):  # added by the test
                del r._items[name]
                r._meta.pop(name, None)
            elif name in items and r._items[name] is not items[name]:  # overwritten by the test
                r._items[name], r._meta[name] = items[name], meta[name]
        for name in items:
            r._items.setdefault(name, items[name])
            r._meta.setdefault(name, meta[name])
        r._plugins_loaded = loaded
        r.plugin_errors.clear()
        r.plugin_errors.update(errors)


def need_module(name: str, why: str):
    """Import ``name`` (a package of the dev extra that .ci/run installs): missing in CI (CI=true)
    is a failure, on a developer machine a skip that says how to install it."""
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError as exc:
        if os.environ.get("CI"):
            pytest.fail(f"{name} is missing in CI ({why}): {exc}")
        pytest.skip(f"{name} not installed ({why}; pip install -e '.[dev]')")


# --------------------------------------------------------------------------- skips, reported and bounded

#: the reasons a test may skip for in CI (.ci/run sets CONFBENCH_STRICT_SKIPS=1): an optional runtime
#: .ci/run does not install (torch, TensorFlow, the stereo_matching library), a licence, data or
#: weights outside the repository, a CPU or OS feature of the host, a system program .ci/run installs
#: only where apt-get is usable (Chromium). A skip for any other reason (a dev-extra or core package
#: missing, a new skip nobody listed) fails the run.
ALLOWED_SKIPS = ("torch", "tensorflow", "licence", "stereo_matching", "host lacks", "explicit-simd backend",
                 "chromium not installed",
                 "glibc", "fcntl", "/proc", "pdflatex", "shared data not available", "shared model not available",
                 "shared frame not available", "../shared", "checkpoint", "confbench_tf_python")
_SKIPS: list = []


def pytest_runtest_logreport(report):
    if report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        _SKIPS.append((report.nodeid, reason.removeprefix("Skipped: ")))


def pytest_collectreport(report):
    """A module skipped at collection (``pytest.importorskip`` at its top) is a skip too."""
    if report.skipped:
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        _SKIPS.append((report.nodeid, reason.removeprefix("Skipped: ")))


def _allowed(reason: str) -> bool:
    return any(w in reason.lower() for w in ALLOWED_SKIPS)


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    if not _SKIPS:
        return
    terminalreporter.section(f"skips ({len(_SKIPS)})")
    for nodeid, reason in _SKIPS:
        terminalreporter.write_line(f"{'ok ' if _allowed(reason) else 'NOT ALLOWED '}{nodeid}: {reason}")
    bad = getattr(config, "_strict_skips_failed", None)
    if bad:
        terminalreporter.write_line(f"FAILED: {len(bad)} skip(s) for a reason not in tests/conftest.py ALLOWED_SKIPS "
                                    "(CONFBENCH_STRICT_SKIPS=1): install what they need, or list the reason there")


def pytest_sessionfinish(session, exitstatus):
    if os.environ.get("CONFBENCH_STRICT_SKIPS") != "1" or hasattr(session.config, "workerinput"):
        return
    bad = [(n, r) for n, r in _SKIPS if not _allowed(r)]
    if bad:
        session.config._strict_skips_failed = bad
        session.exitstatus = 1
