"""Precomputed confidence methods: raw reading, orientation, log, naming, errors."""
import cv2
import numpy as np
import pytest

from confbench.errors import ConfigError, FormatError, InputError
from confbench.frame import Inputs
from confbench.methods import get_method
from confbench.methods.precomputed import make_precomputed_method, read_confidence

import confbench.inputs.predictions  # noqa: F401  (a broken import fails, never skips)
from confbench.io import write_pfm

H, W = 12, 16


def _inputs(fid="000020_10", shape=(H, W)):
    return Inputs(disparity=np.ones(shape, np.float32), frame_id=fid, dataset="toy", input_name="net")


def _vals(seed=0):
    rng = np.random.default_rng(seed)
    v = rng.normal(0, 2, (H, W)).astype(np.float32)
    v[0, 0], v[0, 1] = 0.0, -3.5  # zero and negative values must survive
    return v


def test_float_maps_keep_zero_and_negative(tmp_path):
    v = _vals()
    np.save(tmp_path / "000020_10.npy", v)
    m = get_method("precomputed", root=str(tmp_path))
    assert m.family == "precomputed" and m.higher_is_better
    out = m(_inputs())
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out, v)
    # PFM: +inf (unknown) -> NaN, the rest raw
    w = v.copy()
    w[3, 3] = np.inf
    write_pfm(tmp_path / "pfm" / "000020_10.pfm", w)
    out = get_method("precomputed", root=str(tmp_path / "pfm"))(_inputs())
    assert np.isnan(out[3, 3]) and out[0, 1] == -3.5 and out[0, 0] == 0


def test_orientation_and_log(tmp_path):
    logsig = _vals(1)
    np.save(tmp_path / "000020_10.npy", logsig)
    unc = get_method("precomputed", root=str(tmp_path), orientation="uncertainty")(_inputs())
    np.testing.assert_array_equal(unc, -logsig)
    sig = get_method("precomputed", root=str(tmp_path), orientation="uncertainty", log=True)(_inputs())
    np.testing.assert_allclose(sig, -np.exp(logsig.astype(np.float64)), rtol=1e-6)
    # the most uncertain pixel (largest log sigma) is the least confident either way
    i = np.unravel_index(np.argmax(logsig), logsig.shape)
    assert sig[i] == sig.min() and unc[i] == unc.min()
    # ranking is unchanged by log
    np.testing.assert_array_equal(np.argsort(sig, axis=None, kind="stable"),
                                  np.argsort(unc, axis=None, kind="stable"))
    conf_log = get_method("precomputed", root=str(tmp_path), log=True)(_inputs())
    np.testing.assert_allclose(conf_log, np.exp(logsig.astype(np.float64)), rtol=1e-6)
    with pytest.raises(ConfigError, match="orientation"):
        get_method("precomputed", root=str(tmp_path), orientation="sigma")(_inputs())


def test_integer_png_scaling(tmp_path):
    raw16 = np.random.default_rng(2).integers(0, 65536, (H, W), dtype=np.uint16)
    raw16[0, 0] = 0
    cv2.imwrite(str(tmp_path / "000020_10.png"), raw16)
    out = get_method("precomputed", root=str(tmp_path))(_inputs())
    np.testing.assert_array_equal(out, (raw16 / 65535.0).astype(np.float32))  # CCNN convention
    assert out[0, 0] == 0  # 0 is a confidence, not invalid
    out = get_method("precomputed", root=str(tmp_path), scale=256)(_inputs())
    np.testing.assert_array_equal(out, (raw16 / 256.0).astype(np.float32))
    out = get_method("precomputed", root=str(tmp_path), invalid=0)(_inputs())
    assert np.isnan(out[0, 0]) and np.isfinite(out[1:]).all()
    raw8 = (raw16 >> 8).astype(np.uint8)
    d8 = tmp_path / "u8"
    d8.mkdir()
    cv2.imwrite(str(d8 / "000020_10.png"), raw8)
    np.testing.assert_array_equal(get_method("precomputed", root=str(d8))(_inputs()),
                                  (raw8 / 255.0).astype(np.float32))
    # a colour-mapped visualisation is refused
    cv2.imwrite(str(d8 / "000020_10.png"), cv2.applyColorMap(raw8, cv2.COLORMAP_JET))
    with pytest.raises(FormatError, match="colour-mapped"):
        get_method("precomputed", root=str(d8))(_inputs())


def test_naming_ids_with_slash_and_pattern(tmp_path):
    v = _vals(3)
    (tmp_path / "seq").mkdir()
    np.save(tmp_path / "seq" / "frame1.npy", v)
    np.testing.assert_array_equal(get_method("precomputed", root=str(tmp_path))(_inputs("seq/frame1")), v)
    np.save(tmp_path / "frame1_conf.npy", -v)
    out = get_method("precomputed", root=str(tmp_path), pattern="{scene}_conf.npy")(_inputs("seq/frame1"))
    np.testing.assert_array_equal(out, -v)


def test_errors_name_the_file(tmp_path):
    np.save(tmp_path / "000020_10.npy", np.zeros((H + 1, W), np.float32))
    with pytest.raises(InputError, match=r"000020_10\.npy: confidence map is 13x16 but .* is 12x16"):
        get_method("precomputed", root=str(tmp_path))(_inputs())
    with pytest.raises(InputError, match=r"no confidence file for frame 000099_10 .*tried"):
        get_method("precomputed", root=str(tmp_path))(_inputs("000099_10"))
    with pytest.raises(ConfigError, match="needs root"):
        get_method("precomputed")(_inputs())
    with pytest.raises(ConfigError, match="does not exist"):
        get_method("precomputed", root=str(tmp_path / "nope"))(_inputs())
    with pytest.raises(FormatError, match="suffix"):
        (tmp_path / "x.bin").write_bytes(b"1")
        read_confidence(tmp_path / "x.bin")


def test_named_methods(tmp_path):
    v = _vals(4)
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    np.save(a / "000020_10.npy", v)
    np.save(b / "000020_10.npy", 2 * v)
    m = make_precomputed_method("test-SEDNet-official", a, orientation="uncertainty", log=True)
    assert m.name == "test-SEDNet-official" and m.family == "precomputed"
    np.testing.assert_allclose(m(_inputs()), -np.exp(v.astype(np.float64)), rtol=1e-6)
    again = get_method("test-SEDNet-official")
    np.testing.assert_array_equal(again(_inputs()), m(_inputs()))
    assert again.describe()["params"]["orientation"] == "uncertainty"
    # same name, same parameters: fine; other parameters: refused
    make_precomputed_method("test-SEDNet-official", a, orientation="uncertainty", log=True)
    with pytest.raises(ConfigError, match="already registered with other parameters"):
        make_precomputed_method("test-SEDNet-official", b, orientation="uncertainty", log=True)
    from confbench.methods import METHODS, register_method
    if "test-dummy-method" not in METHODS:
        register_method("test-dummy-method", family="other")(lambda inputs: inputs.disparity)
    with pytest.raises(ConfigError, match="by another method"):
        make_precomputed_method("test-dummy-method", b)
    # unregistered variant
    u = make_precomputed_method("test-unregistered", b, register=False)
    np.testing.assert_array_equal(u(_inputs()), 2 * v)
    from confbench.methods import method_names
    assert "test-unregistered" not in method_names() and "test-SEDNet-official" in method_names()


def test_official_ccnn_output(shared_data):
    """The official CCNN outputs (uint16, conf x 65535) read as value / 65535 with zeros kept."""
    p = shared_data / "ccnn-official" / "ccnn-output" / "000020_LR.png"
    if not p.exists():
        pytest.skip(f"missing {p}")
    raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    out = get_method("precomputed", root=str(p.parent))(_inputs("000020_LR", raw.shape))
    np.testing.assert_array_equal(out, (raw / 65535.0).astype(np.float32))
    assert out.min() >= 0 and out.max() <= 1 and (out == 0).sum() == (raw == 0).sum() > 0
