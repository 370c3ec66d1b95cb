"""Is this interpreter, and is every installed dependency, one confbench declares? (issue #37)

The one source of truth is the installed distribution's metadata: ``Requires-Python`` and the
``Requires-Dist`` lines pip recorded from pyproject.toml (``requires-python``, ``dependencies``;
the optional extras are not checked). ``import confbench`` calls :func:`refuse_unsupported`: an
environment that fails is an :class:`UnsupportedEnvironment` (an ImportError) with one line
naming what is installed, what is needed and the pip command that fixes it; left uncaught (the
``confbench`` command, a script) that line is all that is printed, without a traceback.

This module is read by the interpreter it refuses: it uses no syntax or library newer than
Python 3.8.
"""
import sys

#: the distribution whose metadata declares the environment
DIST = "confbench"


class UnsupportedEnvironment(ImportError):
    """The running Python or an installed dependency is not one confbench declares."""


def _python_problem(dist):
    """One line when the running Python is outside ``Requires-Python``, else None (compared by
    release numbers: Requires-Python is ``>=X.Y``, checked by tests/test_supported.py)."""
    need = (dist.metadata.get("Requires-Python") or "").strip()
    if not need.startswith(">=") or "," in need:
        return f"confbench's Requires-Python {need!r} is not of the form '>=X.Y' this check reads (a bug)"
    low = tuple(int(p) for p in need[2:].split("."))
    if tuple(sys.version_info[:len(low)]) >= low:
        return None
    tested = [c.rsplit("::", 1)[1].strip() for c in dist.metadata.get_all("Classifier") or []
              if c.startswith("Programming Language :: Python :: 3.")]
    here = ".".join(map(str, sys.version_info[:3]))
    return (f"confbench needs Python {need} (tested: {', '.join(tested)}); this is Python {here} "
            f"({sys.executable}): install confbench with a supported Python")


def problems():
    """Every way this environment differs from what confbench declares, one line each (empty:
    it is supported)."""
    from importlib import metadata

    try:
        dist = metadata.distribution(DIST)
    except metadata.PackageNotFoundError:
        return [f"{DIST} is not installed (no distribution metadata to check this environment "
                f"against): pip install -e <the confbench checkout>"]
    py = _python_problem(dist)
    if py:
        return [py]  # dependency versions of an unsupported interpreter are beside the point
    try:
        from packaging.requirements import Requirement
    except ImportError:
        need = [r.split(";")[0].strip() for r in dist.requires or [] if r.startswith("packaging")]
        return [f"confbench needs {' '.join(need) or 'packaging'} (not installed): "
                f"pip install '{' '.join(need) or 'packaging'}'"]
    need, installed, missing = [], [], []
    for line in dist.requires or []:
        req = Requirement(line)
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue  # an optional extra, or a dependency of other Pythons only
        try:
            have = metadata.version(req.name)
        except metadata.PackageNotFoundError:
            missing.append(req.name)
        else:
            if req.specifier.contains(have, prereleases=True):
                continue
            installed.append(f"{req.name} {have}")
        need.append(f"{req.name}{req.specifier}")
    if not need:
        return []
    found = "; ".join(f"{k}: {', '.join(v)}" for k, v in (("installed", installed), ("not installed", missing)) if v)
    return [f"confbench needs {', '.join(need)} ({found}): pip install --upgrade "
            + " ".join(f"'{n}'" for n in need)]


def _one_line_hook(previous):
    def hook(kind, value, tb):
        if isinstance(value, UnsupportedEnvironment):
            print(f"confbench: error: {value}", file=sys.stderr)
        else:
            previous(kind, value, tb)
    return hook


def refuse_unsupported():
    """Raise :class:`UnsupportedEnvironment` (one line) unless :func:`problems` is empty; the
    exception, if nothing catches it, prints as that line alone (``sys.excepthook``)."""
    found = problems()
    if found:
        sys.excepthook = _one_line_hook(sys.excepthook)
        raise UnsupportedEnvironment("; ".join(found))
