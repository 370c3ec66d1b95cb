"""Multiply-accumulates (MACs) of an ONNX graph at a given input size, from its shapes alone.

    from confbench.models.flops import count_macs
    c = count_macs("confbench/models/lgc.onnx", height=384, width=1248)
    c.per_output_pixel, c.by_precision      # MACs per output pixel; {"fp32": ..., "int8": ...}

Counted (one MAC = one multiply and one add; biases, activations, pooling, resizing and the
(de)quantisation arithmetic are not counted):

* ``Conv`` / ``QLinearConv`` / ``ConvInteger``: ``N * Cout * Hout * Wout * (Cin / groups) * prod(kernel)``
  (strides, dilations and padding enter through the output shape; dilation does not change the
  MACs per output element);
* ``ConvTranspose``: ``N * Cin * Hin * Win * (Cout / groups) * prod(kernel)`` (every input element
  is scattered through the whole kernel; the outputs cropped by ``pads`` are counted too, as the
  direct algorithm computes them);
* ``MatMul`` / ``MatMulInteger`` / ``QLinearMatMul`` / ``Gemm``: ``batch * M * K * N``.

Precision of each counted node: ``"int8"`` for the integer operators (``QLinear*``, ``*Integer``)
and for a ``Conv`` / ``ConvTranspose`` / ``MatMul`` / ``Gemm`` whose data and weight inputs both
come from ``DequantizeLinear`` (a QDQ graph, which onnxruntime fuses into an integer kernel);
otherwise ``"fp32"``.

Shapes: the graph inputs get the given concrete size, nodes computed from constants only (e.g.
the pad amounts of a PyTorch ``F.pad`` export) are folded with onnx's reference evaluator, then
``onnx.shape_inference`` (with data propagation) gives every tensor's shape. A counted node
whose shapes stay unknown is an error naming it (never a silent zero).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from math import prod
from pathlib import Path
from typing import Dict, List, Optional, Union

from ..errors import ConfbenchError


class MacCountError(ConfbenchError):
    """The MACs of a graph cannot be counted (a missing input size, an unknown shape)."""

CONV_OPS = {"Conv", "QLinearConv", "ConvInteger"}
MATMUL_OPS = {"MatMul", "MatMulInteger", "QLinearMatMul", "Gemm"}
INTEGER_OPS = {"QLinearConv", "ConvInteger", "MatMulInteger", "QLinearMatMul"}
COUNTED_OPS = CONV_OPS | MATMUL_OPS | {"ConvTranspose"}
#: never folded: the weight DequantizeLinear nodes mark a QDQ convolution as int8
_NO_FOLD = {"DequantizeLinear", "QuantizeLinear", "DynamicQuantizeLinear"}


@dataclass
class NodeMacs:
    """One counted node: ``macs`` for the whole input (all of N)."""

    name: str
    op: str
    precision: str
    macs: int


@dataclass
class MacCount:
    """MACs of a graph at one input size (``input_hw``; ``output_hw`` of its first output)."""

    nodes: List[NodeMacs] = field(default_factory=list)
    input_hw: tuple = (0, 0)
    output_hw: tuple = (0, 0)

    @property
    def total(self) -> int:
        return sum(n.macs for n in self.nodes)

    @property
    def by_precision(self) -> Dict[str, int]:
        out: Dict[str, int] = {}
        for n in self.nodes:
            out[n.precision] = out.get(n.precision, 0) + n.macs
        return out

    @property
    def per_output_pixel(self) -> float:
        """MACs per pixel of the (first) output map."""
        return self.total / prod(self.output_hw)

    @property
    def per_input_pixel(self) -> float:
        """MACs per pixel of the (first) input map, i.e. of the padded window fed to the graph."""
        return self.total / prod(self.input_hw)


def _shape(vi) -> Optional[tuple]:
    dims = vi.type.tensor_type.shape.dim
    if not vi.type.tensor_type.HasField("shape"):
        return None
    s = tuple(d.dim_value if d.HasField("dim_value") else None for d in dims)
    return None if any(v is None for v in s) else s


def _fold_constants(model):
    """The model with every node computed from initializers / Constant nodes only replaced by
    initializers of its outputs (onnx's reference evaluator computes them)."""
    import onnx
    from onnx import helper, numpy_helper
    from onnx.reference import ReferenceEvaluator

    g = model.graph
    const = {i.name: numpy_helper.to_array(i) for i in g.initializer}
    keep, folded = [], []
    opset = [o for o in model.opset_import]
    for node in g.node:
        ins = [i for i in node.input if i]
        foldable = (node.op_type not in COUNTED_OPS and node.op_type not in _NO_FOLD
                    and all(i in const for i in ins))
        if foldable:
            try:
                sub = helper.make_model(
                    helper.make_graph([node], "fold", [], [helper.make_tensor_value_info(o, 0, None)
                                                          for o in node.output],
                                      initializer=[numpy_helper.from_array(const[i], i) for i in ins]),
                    opset_imports=opset)
                vals = ReferenceEvaluator(sub).run(None, {})
            except Exception:  # an operator the reference evaluator lacks: keep the node
                keep.append(node)
                continue
            for o, v in zip(node.output, vals):
                const[o] = v
                folded.append(numpy_helper.from_array(v, o))
        else:
            keep.append(node)
    out = onnx.ModelProto()
    out.CopyFrom(model)
    del out.graph.node[:]
    out.graph.node.extend(keep)
    out.graph.initializer.extend(folded)
    return out


def infer_shapes(model, sizes: Dict[str, tuple]):
    """``model`` (ModelProto) with concrete input shapes ``sizes`` {input name: full shape} and every
    tensor shape inferred; returns (model, {tensor name: shape tuple or None})."""
    import onnx
    from onnx import shape_inference

    m = onnx.ModelProto()
    m.CopyFrom(model)
    inits = {i.name for i in m.graph.initializer}
    for inp in m.graph.input:
        if inp.name in inits:
            continue
        if inp.name not in sizes:
            raise MacCountError(f"graph input '{inp.name}' has no size given (given: {sorted(sizes)})")
        dims = inp.type.tensor_type.shape.dim
        want = sizes[inp.name]
        if len(dims) != len(want):
            raise MacCountError(f"graph input '{inp.name}' has rank {len(dims)}, size {want} given")
        for d, v in zip(dims, want):
            d.Clear()
            d.dim_value = int(v)
    m = _fold_constants(m)
    m = shape_inference.infer_shapes(m, data_prop=True)
    shapes = {}
    for vi in list(m.graph.input) + list(m.graph.value_info) + list(m.graph.output):
        shapes[vi.name] = _shape(vi)
    for i in m.graph.initializer:
        shapes[i.name] = tuple(i.dims)
    return m, shapes


def _precision(node, producer) -> str:
    if node.op_type in INTEGER_OPS:
        return "int8"
    srcs = [producer.get(i) for i in node.input[:2]]
    if len(srcs) == 2 and all(s is not None and s.op_type == "DequantizeLinear" for s in srcs):
        return "int8"
    return "fp32"


def _attr(node, name, default=None):
    for a in node.attribute:
        if a.name == name:
            from onnx import helper

            return helper.get_attribute_value(a)
    return default


def node_macs(node, shapes) -> int:
    """MACs of one counted node from the shapes of its tensors (see the module docstring)."""
    op = node.op_type

    def need(name):
        s = shapes.get(name)
        if s is None:
            raise MacCountError(f"{op} node '{node.name}': shape of '{name}' unknown "
                                               "after shape inference; cannot count its MACs")
        return s

    if op in CONV_OPS or op == "ConvTranspose":
        xi, wi = (0, 3) if op == "QLinearConv" else (0, 1)
        x, w, y = need(node.input[xi]), need(node.input[wi]), need(node.output[0])
        groups = int(_attr(node, "group", 1))
        k = prod(w[2:])
        if op == "ConvTranspose":  # weight (Cin, Cout / groups, k...)
            return x[0] * x[1] * prod(x[2:]) * w[1] * k
        if y[1] % groups or x[1] != w[1] * groups:
            raise MacCountError(f"{op} node '{node.name}': {x[1]} input channels, weight {w}, group {groups} disagree")
        return y[0] * y[1] * prod(y[2:]) * w[1] * k  # weight (Cout, Cin / groups, k...)
    if op in ("MatMul", "MatMulInteger", "QLinearMatMul"):
        ai = 0
        a, y = need(node.input[ai]), need(node.output[0])
        K = a[-1]
        return prod(y) * K
    if op == "Gemm":
        a, y = need(node.input[0]), need(node.output[0])
        K = a[0] if int(_attr(node, "transA", 0)) else a[1]
        return prod(y) * K
    raise ValueError(f"not a counted operator: {op}")


def count_macs(model: Union[str, Path, "object"], height: int, width: int, batch: int = 1,
               sizes: Optional[Dict[str, tuple]] = None) -> MacCount:
    """MACs of ``model`` (path or ModelProto) when every 4-D graph input is (batch, C, height, width).

    ``sizes`` overrides the full shape of named inputs. C is taken from the graph (it must be
    fixed there). Returns a :class:`MacCount` (``input_hw`` = (height, width))."""
    import onnx

    m = onnx.load(str(model)) if isinstance(model, (str, Path)) else model
    inits = {i.name for i in m.graph.initializer}
    full = dict(sizes or {})
    for inp in m.graph.input:
        if inp.name in inits or inp.name in full:
            continue
        dims = inp.type.tensor_type.shape.dim
        if len(dims) != 4 or not dims[1].HasField("dim_value"):
            raise MacCountError(f"graph input '{inp.name}' is not (N, C, H, W) with a fixed C; "
                                        "pass sizes={name: shape}")
        full[inp.name] = (batch, dims[1].dim_value, height, width)
    m2, shapes = infer_shapes(m, full)
    producer = {o: n for n in m2.graph.node for o in n.output}
    out = MacCount(input_hw=(height, width))
    for node in m2.graph.node:
        if node.op_type in COUNTED_OPS:
            out.nodes.append(NodeMacs(node.name, node.op_type, _precision(node, producer), node_macs(node, shapes)))
    y = shapes.get(m2.graph.output[0].name)
    if y is None:
        raise MacCountError(f"output '{m2.graph.output[0].name}': shape unknown after shape inference")
    out.output_hw = tuple(y[-2:])
    return out
