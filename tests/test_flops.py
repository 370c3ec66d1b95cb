"""MAC counter of ONNX graphs (confbench/models/flops.py) against closed-form counts written here."""
import json

import numpy as np
import pytest

import onnx  # noqa: F401  (the dev extra: a missing one fails, never skips)
from onnx import TensorProto, helper, numpy_helper  # noqa: E402

from confbench.methods import onnx_models as om  # noqa: E402
from confbench.models.flops import count_macs  # noqa: E402


def _conv_out(n, k, s, p, d):
    return (n + 2 * p - d * (k - 1) - 1) // s + 1


def _model(nodes, inits, cin, out="y", opset=17):
    g = helper.make_graph(nodes, "t", [helper.make_tensor_value_info("x", TensorProto.FLOAT, ["N", cin, "H", "W"])],
                          [helper.make_tensor_value_info(out, TensorProto.FLOAT, None)],
                          initializer=[numpy_helper.from_array(v, k) for k, v in inits.items()])
    return helper.make_model(g, opset_imports=[helper.make_opsetid("", opset)])


@pytest.mark.parametrize("cin,cout,k,stride,dil,pad,groups", [
    (3, 8, 3, 1, 1, 1, 1), (8, 16, 3, 2, 1, 1, 1), (8, 8, 3, 1, 2, 2, 8), (6, 12, 5, 2, 3, 0, 3), (4, 4, 1, 1, 1, 0, 2)])
def test_conv_closed_form(cin, cout, k, stride, dil, pad, groups):
    w = np.zeros((cout, cin // groups, k, k), np.float32)
    node = helper.make_node("Conv", ["x", "w"], ["y"], kernel_shape=[k, k], strides=[stride, stride],
                            dilations=[dil, dil], pads=[pad] * 4, group=groups)
    H, W = 37, 50
    c = count_macs(_model([node], {"w": w}, cin), H, W, batch=2)
    ho, wo = _conv_out(H, k, stride, pad, dil), _conv_out(W, k, stride, pad, dil)
    assert c.total == 2 * cout * ho * wo * (cin // groups) * k * k
    assert c.output_hw == (ho, wo) and c.by_precision == {"fp32": c.total}
    assert c.per_output_pixel == pytest.approx(c.total / (ho * wo))
    assert c.per_input_pixel == pytest.approx(c.total / (H * W))


def test_conv_transpose_closed_form():
    cin, cout, k = 8, 4, 3
    node = helper.make_node("ConvTranspose", ["x", "w"], ["y"], kernel_shape=[k, k], strides=[2, 2],
                            pads=[1, 1, 1, 1], output_padding=[1, 1])
    c = count_macs(_model([node], {"w": np.zeros((cin, cout, k, k), np.float32)}, cin), 10, 12)
    assert c.output_hw == (20, 24)
    assert c.total == cin * 10 * 12 * cout * k * k  # every input element through the whole kernel


def test_matmul_gemm_and_constant_pads():
    """MatMul on (N, C, H, W) x (W, 7); a Pad whose amounts come from a Constant chain (folded)."""
    pads = helper.make_node("Constant", [], ["p0"], value=numpy_helper.from_array(np.array([0, 0, 1, 2, 0, 0, 1, 2], np.int64)))
    neg = helper.make_node("Neg", ["p0"], ["p1"])
    neg2 = helper.make_node("Neg", ["p1"], ["p"])
    pad = helper.make_node("Pad", ["x", "p"], ["xp"])
    mm = helper.make_node("MatMul", ["xp", "b"], ["y"])
    H, W = 5, 6
    m = _model([pads, neg, neg2, pad, mm], {"b": np.zeros((W + 4, 7), np.float32)}, 3)
    c = count_macs(m, H, W)
    assert c.total == 3 * (H + 2) * 7 * (W + 4)
    g = helper.make_node("Gemm", ["a", "bt"], ["y"], transB=1)
    gm = helper.make_model(helper.make_graph(
        [g], "g", [helper.make_tensor_value_info("a", TensorProto.FLOAT, [11, 13])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, None)],
        initializer=[numpy_helper.from_array(np.zeros((17, 13), np.float32), "bt")]),
        opset_imports=[helper.make_opsetid("", 17)])
    assert count_macs(gm, 0, 0, sizes={"a": (11, 13)}).total == 11 * 13 * 17


def test_qdq_and_qlinear_convs_are_int8():
    cin, cout = 4, 6
    s = numpy_helper.from_array(np.array(0.1, np.float32), "s")
    z = numpy_helper.from_array(np.array(0, np.uint8), "z")
    zw = numpy_helper.from_array(np.array(0, np.int8), "zw")
    nodes = [helper.make_node("QuantizeLinear", ["x", "s", "z"], ["xq"]),
             helper.make_node("DequantizeLinear", ["xq", "s", "z"], ["xd"]),
             helper.make_node("DequantizeLinear", ["wq", "s", "zw"], ["wd"]),
             helper.make_node("Conv", ["xd", "wd"], ["c1"], kernel_shape=[3, 3]),
             helper.make_node("Conv", ["c1", "wf"], ["y"], kernel_shape=[1, 1])]
    inits = {"wq": np.zeros((cout, cin, 3, 3), np.int8), "wf": np.zeros((2, cout, 1, 1), np.float32)}
    g = _model(nodes, inits, cin)
    g.graph.initializer.extend([s, z, zw])
    c = count_macs(g, 9, 10)
    assert c.by_precision == {"int8": cout * 7 * 8 * cin * 9, "fp32": 2 * 7 * 8 * cout}
    ql = helper.make_node("QLinearConv", ["xq", "s", "z", "wq", "s", "zw", "s", "z"], ["yq"], kernel_shape=[3, 3])
    nodes = [helper.make_node("QuantizeLinear", ["x", "s", "z"], ["xq"]), ql,
             helper.make_node("DequantizeLinear", ["yq", "s", "z"], ["y"])]
    g = _model(nodes, {"wq": inits["wq"]}, cin)
    g.graph.initializer.extend([s, z, zw])
    assert count_macs(g, 9, 10).by_precision == {"int8": cout * 7 * 8 * cin * 9}


# ----- the shipped models, hand-derived from the layer lists of baselines/models.py -----

def _tower(hp, wp, cin=1):
    """four 3x3 valid convs to 64 channels on an hp x wp input."""
    ch = [cin, 64, 64, 64, 64]
    return sum(ch[i] * 64 * 9 * (hp - 2 * (i + 1)) * (wp - 2 * (i + 1)) for i in range(4))


def ccnn_macs(hp, wp):
    return _tower(hp, wp) + (hp - 8) * (wp - 8) * (64 * 100 + 100 * 100 + 100 * 1)


def lgc_macs(H, W):
    P = H * W
    local = ccnn_macs(H + 8, W + 8)
    glob = (P * 9 * (3 * 32 + 1 * 32 + 64 * 64) + P // 4 * 9 * 64 * 128 + P // 16 * 9 * 128 * 256
            + P // 64 * 9 * 256 * 512
            # decoders: transposed conv (counted on its input) + conv on the concatenation
            + P // 256 * 9 * 512 * 256 + P // 64 * 9 * (256 + 512) * 256
            + P // 64 * 9 * 256 * 128 + P // 16 * 9 * (128 + 256) * 128
            + P // 16 * 9 * 128 * 64 + P // 4 * 9 * (64 + 128) * 64
            + P // 4 * 9 * 64 * 32 + P * 9 * (32 + 64) * 32
            + P * 9 * 32 * 1)
    fusion = 3 * _tower(H + 8, W + 8) + P * (192 * 100 + 100 * 100 + 100)
    return local + glob + fusion


def otb_macs(H, W):
    P = H * W
    return (P * 9 * (1 * 32 + 32 * 32) + P // 4 * 9 * 32 * 128 + P // 16 * 9 * 128 * 256 + P // 64 * 9 * 256 * 512
            + P // 64 * 9 * (512 * 256 + (256 + 512) * 256)
            + P // 16 * 9 * (256 * 128 + (128 + 256) * 128)
            + P // 4 * 9 * (128 * 64 + (64 + 128) * 64)
            + P * 9 * (64 * 32 + (32 + 32) * 32)
            + P * 9 * 32)


@pytest.mark.parametrize("name", ["ccnn", "lgc", "otb"])
@pytest.mark.parametrize("int8", [False, True])
def test_shipped_models_match_layer_lists(name, int8):
    H, W = 48, 80
    path = om.default_model_path(f"{name}-int8" if int8 else name)
    if name == "ccnn":
        c, want, out = count_macs(path, H + 8, W + 8), ccnn_macs(H + 8, W + 8), (H, W)
    else:
        c, want, out = count_macs(path, H, W), {"lgc": lgc_macs, "otb": otb_macs}[name](H, W), (H, W)
    assert c.output_hw == out
    assert c.total == want
    if int8:
        # the fp32 part is exactly the convolutions the sidecar says were kept float32
        side = json.loads(path.with_suffix(".json").read_text())["quantization"]["float32_nodes"]
        fp = {n.name for n in c.nodes if n.precision == "fp32"}
        assert fp == {n for n in side if n.endswith("Conv")}
        assert c.by_precision["int8"] > 0.98 * c.total
    else:
        assert set(c.by_precision) == {"fp32"}


def test_missing_input_size_is_an_error():
    from confbench.errors import ConfbenchError
    from confbench.models.flops import infer_shapes

    node = helper.make_node("Conv", ["x", "w"], ["y"], kernel_shape=[3, 3])
    m = _model([node], {"w": np.zeros((2, 3, 3, 3), np.float32)}, 3)
    with pytest.raises(ConfbenchError, match="no size given"):
        infer_shapes(m, {})


@pytest.mark.parametrize("name", ["ccnn-int8", "lgc-int8", "otb-int8"])
def test_onnxruntime_precision_of_the_int8_graphs(name):
    """What onnxruntime runs: its integer operators counted in the optimised graph it writes;
    every ConvTranspose runs float (its CPU provider has no integer ConvTranspose)."""
    import onnxruntime  # noqa: F401  (a core dependency)
    from confbench.models.ort_precision import as_run, onnxruntime_int8_nodes

    path = om.default_model_path(name)
    int8 = onnxruntime_int8_nodes(path)
    c = as_run(count_macs(path, 48, 80 if name != "ccnn-int8" else 88), int8)
    counted = {n.name for n in c.nodes}
    assert int8 <= counted, "an integer kernel outside the counted convolutions"
    assert all(n.precision == "fp32" for n in c.nodes if n.op == "ConvTranspose")
    assert {n.name for n in c.nodes if n.precision == "int8"} == int8
    assert len(int8) >= len(counted) - 6
