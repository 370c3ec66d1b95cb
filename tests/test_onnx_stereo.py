"""`confbench predict`: tiny ONNX stereo models built here, one per preset's tensor convention."""
import json

import cv2
import numpy as np
import pytest

import onnx  # the dev extra: a missing onnx fails, never skips
import onnxruntime  # noqa: F401
from onnx import TensorProto, helper, numpy_helper  # noqa: E402

from confbench.errors import ConfigError, InputError  # noqa: E402
from confbench.frame import Frame  # noqa: E402
from confbench.inputs import onnx_stereo as os_  # noqa: E402
from confbench.inputs.onnx_stereo import StereoNet, predict_dataset  # noqa: E402


# ----------------------------------------------------------------------------- model builders

class G:
    """A tiny graph builder: nodes + int64/float initialisers with unique names."""

    def __init__(self):
        self.nodes, self.inits, self.n = [], [], 0

    def _name(self, p):
        self.n += 1
        return f"{p}{self.n}"

    def const(self, value, dtype=np.float32):
        name = self._name("c")
        self.inits.append(numpy_helper.from_array(np.asarray(value, dtype), name))
        return name

    def op(self, op, *inputs, out=None, **attrs):
        out = out or self._name(op.lower())
        self.nodes.append(helper.make_node(op, list(inputs), [out], **attrs))
        return out

    def channels(self, x, a, b):
        return self.op("Slice", x, self.const([a], np.int64), self.const([b], np.int64), self.const([1], np.int64))

    def save(self, path, inputs, outputs):
        vi = [helper.make_tensor_value_info(n, TensorProto.FLOAT, s) for n, s in inputs]
        vo = [helper.make_tensor_value_info(n, TensorProto.FLOAT, s) for n, s in outputs]
        graph = helper.make_graph(self.nodes, "tiny", vi, vo, initializer=self.inits)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
        model.ir_version = 8
        onnx.checker.check_model(model)
        onnx.save(model, str(path))
        return path


DYN = [1, 3, "H", "W"]


def pair_model(path, names=("left", "right"), neg=False, out_shape=(1, 1, "H", "W"), shape=DYN):
    """disparity = channel 0 of the input named ``names[0]`` (x -1 when ``neg``)."""
    g = G()
    d = g.channels(names[0], 0, 1)
    d = g.op("Neg", d, out="disp") if neg else g.op("Identity", d, out="disp")
    g.op("Add", names[1], g.const(0.0), out="unused_right")  # consume the other input too
    return g.save(path, [(names[0], shape), (names[1], shape)], [("disp", list(out_shape)),
                                                                 ("unused_right", shape)])


def igev_model(path, shape=(1, 6, "H", "W")):
    """images (left RGB, right RGB) -> disparity = 2 * right R + left R."""
    g = G()
    out = g.op("Add", g.op("Mul", g.channels("images", 3, 4), g.const(2.0)), g.channels("images", 0, 1),
               out="disparity")
    hw = list(shape[2:])
    return g.save(path, [("images", list(shape))], [(out, [1, 1] + hw)])


def crestereo_model(path, h=32, w=48, const=4.0):
    """Fixed-size left/right -> output N x 2 x H x W: channel 0 = const, channel 1 = left channel 0."""
    g = G()
    c0 = g.channels("left", 0, 1)
    flat = g.op("Add", g.op("Mul", c0, g.const(0.0)), g.const(const))
    flat = g.op("Add", flat, g.op("Mul", g.channels("right", 0, 1), g.const(0.0)))
    g.op("Concat", flat, c0, out="output", axis=1)
    s = [1, 3, h, w]
    return g.save(path, [("left", s), ("right", s)], [("output", [1, 2, h, w])])


def combined_model(path, h=32, w=48):
    """init_* (half size) + next_* -> next_output channel 0 = 3 + 0 * mean(init_left)."""
    g = G()
    flat = g.op("Add", g.op("Mul", g.channels("next_left", 0, 1), g.const(0.0)), g.const(3.0))
    m = g.op("ReduceMean", g.op("Add", "init_left", "init_right"), keepdims=1)
    flat = g.op("Add", flat, g.op("Mul", m, g.const(0.0)))
    flat = g.op("Add", flat, g.op("Mul", g.channels("next_right", 0, 1), g.const(0.0)))
    g.op("Concat", flat, flat, out="next_output", axis=1)
    full, half = [1, 3, h, w], [1, 3, h // 2, w // 2]
    return g.save(path, [("init_left", half), ("init_right", half), ("next_left", full), ("next_right", full)],
                  [("next_output", [1, 2, h, w])])


def flow_model(path, h=32, w=48):
    """left, right, flow_init (half size) -> output channel 0 = 5 + mean(flow_init)."""
    g = G()
    flat = g.op("Add", g.op("Mul", g.channels("left", 0, 1), g.const(0.0)), g.const(5.0))
    flat = g.op("Add", flat, g.op("Mul", g.channels("right", 0, 1), g.const(0.0)))
    flat = g.op("Add", flat, g.op("ReduceMean", "flow_init", keepdims=1))
    g.op("Concat", flat, flat, out="output", axis=1)
    s = [1, 3, h, w]
    return g.save(path, [("left", s), ("right", s), ("flow_init", [1, 2, h // 2, w // 2])],
                  [("output", [1, 2, h, w])])


def init_model(path, h=16, w=24):
    """A no-flow half-size model: output N x 2 x h x w = 1 everywhere."""
    g = G()
    flat = g.op("Add", g.op("Mul", g.channels("left", 0, 1), g.const(0.0)), g.const(1.0))
    flat = g.op("Add", flat, g.op("Mul", g.channels("right", 0, 1), g.const(0.0)))
    g.op("Concat", flat, flat, out="output", axis=1)
    s = [1, 3, h, w]
    return g.save(path, [("left", s), ("right", s)], [("output", [1, 2, h, w])])


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    d = tmp_path_factory.mktemp("onnx")
    return {
        "pair": pair_model(d / "pair.onnx"),
        "pair_swapped": pair_model(d / "swapped.onnx", names=("im_left", "im_right")),
        "neg": pair_model(d / "neg.onnx", neg=True),
        "igev": igev_model(d / "igev.onnx"),
        "igev_static": igev_model(d / "igev_static.onnx", shape=(1, 6, 64, 96)),
        "cre": crestereo_model(d / "cre.onnx"),
        "combined": combined_model(d / "combined.onnx"),
        "flow": flow_model(d / "flow.onnx"),
        "init": init_model(d / "init.onnx"),
    }


def _pair(h=50, w=70, seed=0):
    rng = np.random.default_rng(seed)
    left = rng.integers(1, 256, (h, w, 3), dtype=np.uint8)
    right = rng.integers(1, 256, (h, w, 3), dtype=np.uint8)
    return left, right


# ----------------------------------------------------------------------------- geometry + conventions

def test_generic_pad_and_crop_exact(models):
    left, right = _pair()
    net = StereoNet(models["pair"])
    assert net.layout == "pair"
    plan = net.plan(50, 70)
    assert plan == {"mode": "pad", "size": (64, 96), "pad": (7, 7, 13, 13)}
    d = net.predict(left, right)
    assert d.dtype == np.float32 and d.shape == (50, 70)
    np.testing.assert_array_equal(d, left[..., 0].astype(np.float32))  # RGB: channel 0 = R, crop aligned
    # channel order and normalisation
    np.testing.assert_array_equal(StereoNet(models["pair"], channel_order="bgr").predict(left, right),
                                  left[..., 2].astype(np.float32))
    np.testing.assert_allclose(StereoNet(models["pair"], normalize="unit").predict(left, right),
                               left[..., 0] / 255.0, rtol=1e-6)
    np.testing.assert_allclose(StereoNet(models["pair"], normalize="imagenet").predict(left, right),
                               (left[..., 0] / 255.0 - 0.485) / 0.229, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(StereoNet(models["pair"], normalize="signed").predict(left, right),
                               left[..., 0] / 127.5 - 1, rtol=1e-5, atol=1e-6)
    # no padding needed -> native
    assert StereoNet(models["pair"], pad_multiple=1).plan(50, 70)["mode"] == "native"


def test_pair_inputs_matched_by_name(models):
    left, right = _pair(seed=1)
    net = StereoNet(models["pair_swapped"])
    assert net.feed_names == {"left": "im_left", "right": "im_right"}
    np.testing.assert_array_equal(net.predict(left, right), left[..., 0].astype(np.float32))


def test_igev_stacked_order_and_static_pad(models):
    left, right = _pair(seed=2)
    expect = 2 * right[..., 0].astype(np.float32) + left[..., 0]
    net = StereoNet(models["igev"], preset="igev")
    assert net.layout == "stacked" and net.output_name == "disparity"
    np.testing.assert_array_equal(net.predict(left, right), expect)
    st = StereoNet(models["igev_static"], preset="igev")
    assert st.plan(50, 70) == {"mode": "pad", "size": (64, 96), "pad": (7, 7, 13, 13)}
    np.testing.assert_array_equal(st.predict(left, right), expect)
    # an image larger than the fixed size is resized, and the disparity rescaled by W / 96
    big_l, big_r = _pair(80, 120, seed=3)
    assert st.plan(80, 120)["mode"] == "resize"
    d = st.predict(big_l, big_r)
    small = 2 * cv2.resize(big_r, (96, 64), interpolation=cv2.INTER_LINEAR)[..., 0].astype(np.float32) \
        + cv2.resize(big_l, (96, 64), interpolation=cv2.INTER_LINEAR)[..., 0]
    ref = cv2.resize(small, (120, 80), interpolation=cv2.INTER_LINEAR) * (120 / 96)
    np.testing.assert_allclose(d, ref, rtol=1e-5, atol=1e-3)


def test_crestereo_fixed_size_resize_rescale(models):
    net = StereoNet(models["cre"], preset="crestereo")
    assert net.layout == "pair" and net.cfg["channel_order"] == "bgr"
    for h, w in [(50, 70), (64, 96), (20, 30)]:
        left, right = _pair(h, w, seed=h)
        assert net.plan(h, w) == {"mode": "resize", "size": (32, 48), "pad": (0, 0, 0, 0)}
        d = net.predict(left, right)
        assert d.shape == (h, w)
        np.testing.assert_allclose(d, 4.0 * w / 48, rtol=1e-5)  # channel 0, x original / model width
    left, right = _pair(32, 48, seed=9)
    d = StereoNet(models["cre"], preset="crestereo", output_channel=1).predict(left, right)
    np.testing.assert_array_equal(d, left[..., 2].astype(np.float32))  # BGR: channel 0 fed = blue


def test_crestereo_two_stage_exports(models):
    left, right = _pair(40, 60, seed=4)
    net = StereoNet(models["combined"], preset="crestereo")
    assert net.layout == "combined" and net.output_name == "next_output"
    np.testing.assert_allclose(net.predict(left, right), 3.0 * 60 / 48, rtol=1e-5)  # fed 16x24 + 32x48
    flow = StereoNet(models["flow"], preset="crestereo")
    assert flow.layout == "pair_flow" and flow.describe()["flow_init"] == "zeros"
    np.testing.assert_allclose(flow.predict(left, right), 5.0 * 60 / 48, rtol=1e-5)
    two = StereoNet(models["flow"], preset="crestereo", init_model=models["init"])
    assert two.describe()["flow_init"] == "init_model"
    np.testing.assert_allclose(two.predict(left, right), 6.0 * 60 / 48, rtol=1e-5)  # flow_init = 1
    with pytest.raises(ConfigError, match="only used with a flow_init"):
        StereoNet(models["cre"], preset="crestereo", init_model=models["init"])


def test_preset_mismatch_errors(models):
    with pytest.raises(ConfigError, match="do not match preset 'igev'.*6 x H x W"):
        StereoNet(models["pair"], preset="igev")
    with pytest.raises(ConfigError, match="do not match preset 'crestereo'"):
        StereoNet(models["igev"], preset="crestereo")
    with pytest.raises(ConfigError, match="fixed input size"):
        StereoNet(models["cre"], preset="crestereo", input_size=(64, 64)).plan(10, 10)
    with pytest.raises(ConfigError, match="not found"):
        StereoNet(models["pair"].parent / "nope.onnx")
    with pytest.raises(ConfigError, match="normalize"):
        StereoNet(models["pair"], normalize="zscore")


def test_negative_output_detected(models, tmp_path):
    left, right = _pair(seed=5)
    frame = _frames(tmp_path, [("f0", left, right)])
    with pytest.raises(InputError, match="output_scale=-1"):
        predict_dataset(models["neg"], frame, tmp_path / "out", progress=False)
    paths = predict_dataset(models["neg"], frame, tmp_path / "out", output_scale=-1, progress=False)
    from confbench.io import read_disparity
    np.testing.assert_array_equal(read_disparity(paths[0]), left[..., 0].astype(np.float32))


# ----------------------------------------------------------------------------- predict_dataset

def _frames(tmp_path, items):
    frames = []
    for fid, left, right in items:
        d = tmp_path / "imgs" / fid
        d.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(d / "l.png"), cv2.cvtColor(left, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(d / "r.png"), cv2.cvtColor(right, cv2.COLOR_RGB2BGR))
        frames.append(Frame(dataset="toy", frame_id=fid, left_path=d / "l.png", right_path=d / "r.png"))
    return frames


@pytest.mark.parametrize("fmt", ["pfm", "npy", "png"])
def test_predict_dataset_round_trip_and_resume(models, tmp_path, monkeypatch, fmt):
    from confbench.io import read_disparity

    items = [("a", *_pair(50, 70, seed=6)), ("seq/b", *_pair(33, 41, seed=7))]
    frames = _frames(tmp_path, items)
    out = tmp_path / "pred"
    # output_scale 0.25 keeps values below KITTI PNG's 256-px ceiling
    paths = predict_dataset(models["igev"], frames, out, preset="igev", fmt=fmt, output_scale=0.25,
                            progress=False)
    suffix = {"pfm": ".pfm", "npy": ".npy", "png": ".png"}[fmt]
    assert paths == [out / f"a{suffix}", out / "seq" / f"b{suffix}"]
    for p, (_, left, right) in zip(paths, items):
        expect = (2 * right[..., 0].astype(np.float32) + left[..., 0]) * 0.25
        got = read_disparity(p)
        tol = 1 / 256 if fmt == "png" else 0
        np.testing.assert_allclose(got, expect, atol=tol)
    rec = json.loads((out / "predict.json").read_text())
    assert rec["preset"] == "igev" and len(rec["model_sha256"]) == 64 and rec["layout"] == "stacked"
    assert rec["output_scale"] == 0.25
    assert not [p for p in out.rglob(".*")]  # no temporary files left
    # resumable: nothing is recomputed, files untouched
    mtimes = [p.stat().st_mtime_ns for p in paths]
    monkeypatch.setattr(os_, "StereoNet", lambda *a, **k: pytest.fail("model loaded although all frames exist"))
    assert predict_dataset(models["igev"], frames, out, preset="igev", fmt=fmt, progress=False) == paths
    assert [p.stat().st_mtime_ns for p in paths] == mtimes


def test_predict_resumes_missing_frames_only(models, tmp_path):
    items = [("a", *_pair(20, 30, seed=1)), ("b", *_pair(20, 30, seed=2))]
    frames = _frames(tmp_path, items)
    out = tmp_path / "pred"
    predict_dataset(models["pair"], frames[:1], out, progress=False)
    before = (out / "a.pfm").stat().st_mtime_ns
    predict_dataset(models["pair"], frames, out, progress=False)
    assert (out / "b.pfm").exists() and (out / "a.pfm").stat().st_mtime_ns == before


def test_cli_arguments():
    from confbench import cli

    a = cli.build_parser().parse_args(["predict", "--onnx", "m.onnx", "--dataset", "kitti2015", "--out", "o",
                                       "--preset", "crestereo", "--input-size", "480x640", "--output-scale", "-1"])
    assert a.preset == "crestereo" and cli._parse_size(a.input_size) == (480, 640) and a.output_scale == -1
    assert a.fmt == "pfm" and a.func is cli.cmd_predict
    with pytest.raises(ConfigError, match="HxW"):
        cli._parse_size("480")


def test_predict_writes_the_kitti_and_middeval3_submission_layouts(models, tmp_path):
    """--layout kitti: <out>/disp_0/<id>.png; --layout middlebury: <out>/training<res>/<Scene>/disp0<NAME>.pfm
    with time<NAME>.txt; a files input reads both back (the layouts FileLayout knows)."""
    from confbench.inputs.predictions import FileLayout
    from confbench.io import read_disparity

    items = [("000001_10", *_pair(20, 30, seed=3))]
    kitti = _frames(tmp_path / "k", items)
    out = tmp_path / "kitti"
    (p,) = predict_dataset(models["igev"], kitti, out, preset="igev", output_scale=0.25, progress=False, layout="kitti")
    assert p == out / "disp_0" / "000001_10.png" and FileLayout(out).find(kitti[0]) == p
    assert read_disparity(p).shape == (20, 30)
    mb = [Frame(dataset="middlebury", frame_id="Motorcycle", left_path=kitti[0].left_path, right_path=kitti[0].right_path,
                meta={"resolution": "Q", "scene": "Motorcycle"})]
    out = tmp_path / "mb"
    (p,) = predict_dataset(models["igev"], mb, out, preset="igev", progress=False, layout="middlebury", name="IGEV")
    assert p == out / "trainingQ" / "Motorcycle" / "disp0IGEV.pfm" and FileLayout(out).find(mb[0]) == p
    assert float((p.parent / "timeIGEV.txt").read_text()) > 0
    with pytest.raises(ConfigError, match="MiddEval3 names are letters and digits"):
        predict_dataset(models["igev"], mb, out, preset="igev", progress=False, layout="middlebury", name="IG-EV")
