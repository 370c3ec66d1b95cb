"""Registry behaviour: decorator registration, did-you-mean errors, entry-point plugins."""
import sys
import subprocess
import textwrap

import numpy as np
import pytest

from confbench.errors import ConfbenchError, UnknownNameError
from confbench.frame import Inputs
from confbench.registry import Registry


def test_register_get_and_suggestions():
    reg = Registry("thing")

    @reg.register("ddcv-ref", family="x")
    def f():
        return 1

    assert reg.get("ddcv-ref") is f
    assert reg.meta("ddcv-ref") == {"family": "x"}
    with pytest.raises(UnknownNameError) as ei:
        reg.get("ddcv-rf")
    msg = str(ei.value)
    assert "did you mean 'ddcv-ref'" in msg and "unknown thing 'ddcv-rf'" in msg
    with pytest.raises(ConfbenchError):
        reg.register("ddcv-ref", lambda: 2)


def test_method_needs_are_checked():
    from confbench.errors import MissingInputError
    from confbench.methods import get_method, register_method

    @register_method("_test_needs_prior", family="other", needs={"disparity", "reldepth"})
    def _m(inputs, k: float = 1.0):
        return inputs.reldepth * k

    m = get_method("_test_needs_prior", k=2.0)
    d = np.ones((4, 5), np.float32)
    with pytest.raises(MissingInputError, match="reldepth"):
        m(Inputs(disparity=d))
    out = m(Inputs(disparity=d, reldepth=d))
    assert out.dtype == np.float32 and out.shape == (4, 5) and np.all(out == 2)
    with pytest.raises(ConfbenchError, match="no parameter"):
        get_method("_test_needs_prior", sigma=3)


def test_unknown_method_suggests():
    from confbench.methods import get_method

    with pytest.raises(UnknownNameError, match="did you mean"):
        get_method("ddcv-reff")  # a built-in name, not one another test registered


def test_entry_point_plugin(tmp_path, monkeypatch):
    """A method shipped by another distribution through the confbench.methods group is found."""
    from confbench.methods import base

    mod = tmp_path / "cb_plugin_mod.py"
    mod.write_text(textwrap.dedent('''
        import numpy as np
        from confbench.methods import register_method

        @register_method("plugin-const", family="other", needs={"disparity"})
        def plugin_const(inputs):
            return np.full(inputs.shape, 0.5, np.float32)
    '''))
    dist = tmp_path / "cb_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: cb-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[confbench.methods]\nplugin-const = cb_plugin_mod\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(base.METHODS, "_plugins_loaded", False)
    assert "plugin-const" in base.METHODS.names()
    m = base.get_method("plugin-const")
    out = m(Inputs(disparity=np.zeros((3, 3), np.float32)))
    assert np.all(out == 0.5)


def test_example_plugin_file_registers(monkeypatch):
    """The README's ~10-line example plugin works as written."""
    from pathlib import Path

    ex = Path(__file__).resolve().parents[1] / "examples" / "plugin_example"
    monkeypatch.syspath_prepend(str(ex))
    sys.modules.pop("confbench_example_plugin", None)
    import confbench_example_plugin  # noqa: F401
    from confbench.methods import get_method

    d = np.arange(30, dtype=np.float32).reshape(5, 6)
    d[2, 3] = 100
    c = get_method("example-smooth")(Inputs(disparity=d))
    assert c.shape == d.shape and c[2, 3] == c.min()


def test_listing_the_methods_imports_no_optional_heavy_package():
    """Every process (CLI call, pool or Dask worker) lists the registry: Pandora and xarray (~2 s
    to import) are imported only when a Pandora measure runs."""
    code = ("import sys; from confbench.methods.base import method_names; names = method_names(); "
            "print(sorted(m for m in ('pandora', 'xarray', 'torch', 'tensorflow') if m in sys.modules)); "
            "print('pandora-ambiguity' in names)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded, registered = r.stdout.split()[:-1], r.stdout.split()[-1]
    assert " ".join(loaded) == "[]", r.stdout
    import importlib.util
    assert registered == str(importlib.util.find_spec("pandora") is not None)
