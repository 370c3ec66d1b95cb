"""FileLayout: candidate namings, errors naming every path tried, shape/validity checks."""

import cv2
import numpy as np
import pytest

from confbench.errors import FormatError, InputError
from confbench.frame import Frame
from confbench.inputs.predictions import FileLayout, find_stack, load_prediction, missing_report
from confbench.io import write_disparity, write_kitti_png, write_pfm

RNG = np.random.default_rng(5)


def fr(fid, **meta):
    return Frame("test", fid, None, None, meta=meta)


def d(h=4, w=6):
    return RNG.uniform(1, 50, (h, w)).astype(np.float32)


def test_plain_names_and_kitti_submission(tmp_path):
    a = d()
    np.save(tmp_path / "000046_10.npy", a)
    L = FileLayout(tmp_path)
    assert L.find(fr("000046_10")) == tmp_path / "000046_10.npy"
    np.testing.assert_array_equal(L.load(fr("000046_10"), (4, 6)), a)
    write_kitti_png(tmp_path / "disp_0" / "000005_10.png", a)
    assert L.find(fr("000005_10")) == tmp_path / "disp_0" / "000005_10.png"
    # a frame id with '/'
    write_pfm(tmp_path / "Q" / "Motorcycle.pfm", a)
    assert L.find(fr("Q/Motorcycle")) == tmp_path / "Q" / "Motorcycle.pfm"


def test_not_found_lists_root_frame_and_paths(tmp_path):
    L = FileLayout(tmp_path, kind="relative depth")
    with pytest.raises(InputError) as ei:
        L.find(fr("000046_10"))
    msg = str(ei.value)
    assert "relative depth" in msg and "000046_10" in msg and str(tmp_path) in msg
    for c in L.candidates(fr("000046_10")):
        assert str(c) in msg
    assert len(missing_report([fr("a"), fr("b")], L)) == 2


def test_shape_mismatch_message(tmp_path):
    write_kitti_png(tmp_path / "000046_10.png", d(370, 1224))
    with pytest.raises(InputError) as ei:
        FileLayout(tmp_path).load(fr("000046_10"), (375, 1242))
    assert str(ei.value) == f"{tmp_path / '000046_10.png'}: prediction is 370x1224 but frame 000046_10 is 375x1242"


def test_middeval3_submission_naming(tmp_path):
    sd = tmp_path / "trainingQ" / "Motorcycle"
    write_pfm(sd / "disp0IGEV.pfm", d())
    write_pfm(sd / "disp0IGEV_s.pfm", d())  # sparse: ignored
    f = fr("Motorcycle", resolution="Q")
    L = FileLayout(tmp_path)
    assert L.find(f) == sd / "disp0IGEV.pfm"
    assert FileLayout(tmp_path, sparse=True).find(f) == sd / "disp0IGEV_s.pfm"
    write_pfm(sd / "disp0RAFT.pfm", d())
    with pytest.raises(InputError, match="2 disparity files match.*disp0IGEV.pfm.*disp0RAFT.pfm"):
        L.find(f)
    assert FileLayout(tmp_path, name="RAFT").find(f) == sd / "disp0RAFT.pfm"
    # multi-resolution id Q/Motorcycle finds the same folder
    assert FileLayout(tmp_path, name="IGEV").find(fr("Q/Motorcycle", resolution="Q")) == sd / "disp0IGEV.pfm"


def test_eth3d_unvita_and_pattern(tmp_path):
    write_pfm(tmp_path / "low_res_two_view" / "electro_1l.pfm", d())
    assert FileLayout(tmp_path).find(fr("electro_1l")).parent.name == "low_res_two_view"
    p = tmp_path / "Motorcycle" / "saved" / "unvita" / "disp0.npy"
    p.parent.mkdir(parents=True)
    np.save(p, d())
    assert FileLayout(tmp_path).find(fr("Motorcycle")) == p
    write_kitti_png(tmp_path / "x" / "000001_10_pred.png", d())
    L = FileLayout(tmp_path, pattern="x/{id}_pred.png")
    assert L.candidates(fr("000001_10")) == [tmp_path / "x" / "000001_10_pred.png"]
    assert L.find(fr("000001_10")).name == "000001_10_pred.png"


def test_explicit_format_filters_candidates_and_options(tmp_path):
    raw = np.array([[5, 65535, 0, 7]], np.uint16)
    cv2.imwrite(str(tmp_path / "000000_10.png"), raw)
    np.save(tmp_path / "000000_10.npy", np.ones((1, 4), np.float32))
    L = FileLayout(tmp_path, fmt="png", scale=1, invalid=65535)
    assert all(c.suffix in (".png", ".tif", ".tiff") for c in L.candidates(fr("000000_10")))
    np.testing.assert_array_equal(L.load(fr("000000_10")), [[5, np.nan, np.nan, 7]])
    # without a format the two candidates are ambiguous: refused with both listed, never picked
    with pytest.raises(InputError, match=r"2 disparity files match frame 000000_10.*000000_10\.png.*000000_10\.npy.*fmt="):
        FileLayout(tmp_path).find(fr("000000_10"))
    assert FileLayout(tmp_path, fmt="npy").find(fr("000000_10")).suffix == ".npy"


def test_negate_and_all_invalid(tmp_path):
    a = d()
    np.save(tmp_path / "f.npy", -a)
    with pytest.raises(FormatError, match="negate"):
        FileLayout(tmp_path).load(fr("f"))
    np.testing.assert_allclose(FileLayout(tmp_path, negate=True).load(fr("f")), a)
    write_disparity(tmp_path / "g.pfm", np.full((4, 6), np.nan, np.float32))
    with pytest.raises(InputError, match="no valid pixel"):
        load_prediction(fr("g"), FileLayout(tmp_path), (4, 6))
    assert load_prediction(fr("f"), FileLayout(tmp_path, negate=True), (4, 6)).dtype == np.float32


def test_non_disparity_kinds_keep_zero_and_negative(tmp_path):
    c = np.array([[0.0, -1.5, 2.0]], np.float32)
    np.save(tmp_path / "c.npy", c)
    np.testing.assert_array_equal(FileLayout(tmp_path, kind="relative depth").load(fr("c")), c)
    conf = np.array([[0, 65535, 32768]], np.uint16)
    cv2.imwrite(str(tmp_path / "k.png"), conf)
    out = FileLayout(tmp_path, kind="confidence", fmt="png", scale=65535).load(fr("k"))
    np.testing.assert_allclose(out, conf / 65535.0)


def test_find_stack(tmp_path):
    L = FileLayout(tmp_path)
    assert find_stack(fr("a"), L) is None
    s = np.stack([d() for _ in range(4)])
    np.save(tmp_path / "a_stack.npy", s)
    np.testing.assert_array_equal(find_stack(fr("a"), L), s)
    s5 = np.stack([d(5, 6) for _ in range(4)])  # H != 4: channel-last is unambiguous
    np.save(tmp_path / "h_stack.npy", np.moveaxis(s5, 0, 2))
    np.testing.assert_array_equal(find_stack(fr("h"), L), s5)
    for k in range(4):
        write_pfm(tmp_path / f"b_s{k}.pfm", s[k])
    np.testing.assert_array_equal(find_stack(fr("b"), L), s)
    (tmp_path / "b_s2.pfm").unlink()
    with pytest.raises(InputError, match="missing b_s2"):
        find_stack(fr("b"), L)
    np.save(tmp_path / "c_stack.npy", s[:3])
    with pytest.raises(InputError, match="expected \\(4, H, W\\)"):
        find_stack(fr("c"), L)
