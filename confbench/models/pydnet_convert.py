"""PyDNet++ TFLite -> ONNX: tf2onnx, then TFLite's dynamic-range ("hybrid") convolution arithmetic.

``optimized_pydnet++.tflite`` is dynamic-range quantised: 35 of its 39
convolutions have int8 weights (one scale per tensor) and float activations.
TFLite's hybrid CONV_2D kernel quantises its float input on the fly: per batch
item ``range = max|x|``, ``q = round(x * (127 / range))`` (half away from
zero, clamped to +-127), an int8 x int8 convolution accumulated in integers,
then ``acc * ((range / 127) * w_scale) + bias``. tf2onnx dequantises the
weights and convolves in float instead, which is a different network: on
KITTI 2015 000046 its output differs from TFLite's by up to 45 (values up to
~330). :func:`emulate_hybrid_convs` rewrites each ``DequantizeLinear -> Conv``
of the tf2onnx graph into exactly that arithmetic with standard ONNX ops
(the integer-valued products are convolved in float32, which is exact while
the partial sums stay below 2**24; ``integer_conv=True`` uses ``ConvInteger``
instead, 2-3x slower, same output on the shared frames).

What "equal" can mean here: the hybrid network is discontinuous in its input
(each layer rounds), so TFLite itself changes its output by up to ~30 (mean
~1) when every input value moves by one float32 ulp; no converter can match
it to 1e-4 end to end. The conversion is verified layer by layer instead
(every hybrid convolution fed TFLite's own input tensor reproduces TFLite's
output to <= 1e-4 of its range), and end to end within TFLite's own
one-ulp sensitivity (``tests/test_pydnet_onnx.py``).

Reference TFLite semantics: the ``ai_edge_litert`` interpreter *without* its
default XNNPACK delegate (= TFLite's reference kernels within 6e-5). The
XNNPACK delegate quantises activations differently (up to 40 from the
reference kernels on the same frame).

:func:`convert_pydnet` runs ``tf2onnx`` in a given interpreter (TensorFlow is
not needed in confbench's environment) and writes the rewritten graph.
"""
from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import numpy as np

from ..errors import ConfigError


def _quantize_input_nodes(p: str, x: str, c127: str, c_half: str, c_one: str, c_zero: str, c_m127: str) -> list:
    """TFLite's dynamic per-tensor input quantisation of ``x`` as ONNX nodes (names prefixed ``p``):
    range = max |x| (1 where 0), q = clip(round_half_away(x * 127 / range), -127, 127) in ``p/qf``."""
    from onnx import TensorProto, helper

    return [
        helper.make_node("Abs", [x], [p + "/abs"]),
        helper.make_node("ReduceMax", [p + "/abs"], [p + "/range"], axes=[1, 2, 3], keepdims=1),  # opset 17
        helper.make_node("Equal", [p + "/range", c_zero], [p + "/is0"]),
        helper.make_node("Where", [p + "/is0", c_one, p + "/range"], [p + "/range1"]),
        helper.make_node("Div", [c127, p + "/range1"], [p + "/inv"]),          # 127 / range
        helper.make_node("Mul", [x, p + "/inv"], [p + "/a"]),
        helper.make_node("Abs", [p + "/a"], [p + "/aa"]),
        helper.make_node("Floor", [p + "/aa"], [p + "/fl"]),
        helper.make_node("Sub", [p + "/aa", p + "/fl"], [p + "/frac"]),        # exact
        helper.make_node("GreaterOrEqual", [p + "/frac", c_half], [p + "/up_b"]),
        helper.make_node("Cast", [p + "/up_b"], [p + "/up"], to=TensorProto.FLOAT),
        helper.make_node("Add", [p + "/fl", p + "/up"], [p + "/r"]),          # round half away from 0
        helper.make_node("Sign", [p + "/a"], [p + "/sg"]),
        helper.make_node("Mul", [p + "/r", p + "/sg"], [p + "/rs"]),
        helper.make_node("Clip", [p + "/rs", c_m127, c127], [p + "/qf"]),
    ]


def emulate_hybrid_convs(model, integer_conv: bool = False):
    """Rewrite every ``DequantizeLinear(int8 W) -> Conv`` of a tf2onnx graph into TFLite's hybrid arithmetic.

    Returns the number of rewritten convolutions. Needs per-tensor weight
    scales with zero point 0 (raises ValueError otherwise).
    """
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    g = model.graph
    inits = {i.name: i for i in g.initializer}
    producers = {o: n for n in g.node for o in n.output}
    consumers = {}
    for n in g.node:
        for i in n.input:
            consumers.setdefault(i, []).append(n)

    def const(name, value, dtype=np.float32):
        g.initializer.append(numpy_helper.from_array(np.asarray(value, dtype), name))
        return name

    c127 = const("hybrid/c127", 127.0)
    c_half = const("hybrid/c0.5", 0.5)
    c_one = const("hybrid/c1", 1.0)
    c_zero = const("hybrid/c0", 0.0)
    c_m127 = const("hybrid/c-127", -127.0)

    new_nodes, n_done, drop = [], 0, set()
    for node in g.node:
        if node.op_type != "Conv" or node.input[1] not in producers or producers[node.input[1]].op_type != "DequantizeLinear":
            new_nodes.append(node)
            continue
        dq = producers[node.input[1]]
        w_name, s_name = dq.input[0], dq.input[1]
        zp = numpy_helper.to_array(inits[dq.input[2]]) if len(dq.input) > 2 else np.zeros((), np.int8)
        scale = numpy_helper.to_array(inits[s_name])
        w = numpy_helper.to_array(inits[w_name])
        if w.dtype != np.int8 or scale.size != 1 or np.any(zp != 0):
            raise ValueError(f"{node.name}: expected int8 weights, one scale, zero point 0 "
                             f"(got {w.dtype}, {scale.size} scales, zero point {zp})")
        if len(consumers[dq.output[0]]) == 1:
            drop.add(dq.output[0])
        p = f"hybrid/{node.output[0]}"
        x, out = node.input[0], node.output[0]
        attrs = {a.name: helper.get_attribute_value(a) for a in node.attribute}
        has_bias = len(node.input) > 2 and bool(node.input[2])
        nn = _quantize_input_nodes(p, x, c127, c_half, c_one, c_zero, c_m127)
        conv_attrs = {k: v for k, v in attrs.items() if k in ("strides", "pads", "dilations", "group",
                                                              "kernel_shape", "auto_pad")}
        if integer_conv:
            nn += [helper.make_node("Cast", [p + "/qf"], [p + "/q"], to=TensorProto.INT8),
                   helper.make_node("ConvInteger", [p + "/q", w_name], [p + "/acc"], **conv_attrs),
                   helper.make_node("Cast", [p + "/acc"], [p + "/accf"], to=TensorProto.FLOAT)]
        else:  # integer-valued floats: exact while partial sums stay below 2**24
            nn += [helper.make_node("Cast", [w_name], [p + "/wf"], to=TensorProto.FLOAT),
                   helper.make_node("Conv", [p + "/qf", p + "/wf"], [p + "/accf"], **conv_attrs)]
        nn += [
            helper.make_node("Div", [p + "/range1", c127], [p + "/sx"]),           # range / 127
            helper.make_node("Mul", [p + "/sx", s_name], [p + "/sf"]),             # * weight scale
            helper.make_node("Mul", [p + "/accf", p + "/sf"], [p + "/y" if has_bias else out]),
        ]
        if has_bias:
            b = numpy_helper.to_array(inits[node.input[2]])
            bname = const(p + "/bias", b.reshape(1, -1, 1, 1))
            nn.append(helper.make_node("Add", [p + "/y", bname], [out]))
        new_nodes.extend(nn)
        n_done += 1
    new_nodes = [n for n in new_nodes if not (n.op_type == "DequantizeLinear" and n.output[0] in drop)]
    del g.node[:]
    g.node.extend(new_nodes)
    used = {i for n in g.node for i in n.input}
    keep = [i for i in g.initializer if i.name in used]
    del g.initializer[:]
    g.initializer.extend(keep)
    onnx.checker.check_model(model)
    return n_done



def run_tf2onnx(tflite, out, python: str, opset: int = 17) -> None:
    """``python -m tf2onnx.convert --tflite TFLITE --output OUT --opset 17`` (ConfigError on failure)."""
    cmd = [str(python), "-m", "tf2onnx.convert", "--tflite", str(tflite), "--output", str(out), "--opset", str(opset)]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:
        raise ConfigError(f"cannot run {python} for tf2onnx ({exc}); fix: pass --tf2onnx-python PATH to a python "
                          f"with tf2onnx and tensorflow-cpu installed") from None
    if r.returncode != 0 or not Path(out).is_file():
        tail = (r.stderr or "").strip().splitlines()[-1:] or ["(no output)"]
        raise ConfigError(f"tf2onnx failed on {tflite} with {python}: {tail[0][:300]}; fix: pass --tf2onnx-python "
                          f"PATH to a python with tf2onnx and tensorflow-cpu (e.g. python -m venv /tmp/conv && "
                          f"/tmp/conv/bin/pip install tf2onnx tensorflow-cpu)")


def convert_pydnet(tflite, out, tf2onnx_python: str, raw=None, integer_conv: bool = False) -> int:
    """Write the TFLite-equivalent ONNX graph of ``tflite`` to ``out``; returns the number of emulated convs.

    ``raw``: an existing tf2onnx output to rewrite instead of running tf2onnx.
    """
    import onnx

    from ..atomic import atomic_write_bytes

    with tempfile.TemporaryDirectory() as td:
        raw_path = Path(raw) if raw else Path(td) / "raw.onnx"
        if raw is None:
            run_tf2onnx(tflite, raw_path, tf2onnx_python)
        m = onnx.load(str(raw_path))
    n = emulate_hybrid_convs(m, integer_conv=integer_conv)
    m.producer_name = "confbench (tf2onnx + TFLite hybrid-convolution emulation)"
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(Path(out), m.SerializeToString())
    return n
