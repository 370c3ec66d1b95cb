"""Which nodes of an ONNX graph onnxruntime's CPU provider runs as integer (int8) kernels.

The MAC counter (:mod:`confbench.models.flops`) labels a node by the graph's format (a QDQ
convolution is int8). What onnxruntime runs can differ: its CPU provider has no integer
``ConvTranspose``, so a QDQ transposed convolution runs as DequantizeLinear -> float
ConvTranspose -> QuantizeLinear; and it fuses a float ``Conv`` that sits between a
DequantizeLinear input and a QuantizeLinear output into ``QLinearConv`` with weights it
quantises itself. :func:`onnxruntime_int8_nodes` reads the graph onnxruntime optimised
(``ORT_ENABLE_ALL``, written to a temporary file) and names the original nodes behind its
integer operators (onnxruntime names a fused node ``<original name>_token_<n>``).
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Set

from .flops import INTEGER_OPS, MacCount, NodeMacs


def onnxruntime_int8_nodes(path) -> Set[str]:
    """Names of the nodes of the model file ``path`` that onnxruntime (CPU provider, graph
    optimisation ``ORT_ENABLE_ALL``, this host) runs as integer kernels."""
    import onnx
    import onnxruntime as ort

    path = Path(path)
    original = {n.name for n in onnx.load(str(path), load_external_data=False).graph.node}
    fd, tmp = tempfile.mkstemp(suffix=".onnx")
    os.close(fd)
    try:
        so = ort.SessionOptions()
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.optimized_model_filepath = tmp
        so.log_severity_level = 3
        ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        opt = onnx.load(tmp)
    finally:
        os.unlink(tmp)
    out = set()
    for n in opt.graph.node:
        if n.op_type in INTEGER_OPS:
            name = n.name.split("_token_")[0]
            if name not in original:
                raise ValueError(f"{path.name}: onnxruntime's integer node '{n.name}' names no node of the graph")
            out.add(name)
    return out


def as_run(count: MacCount, int8_nodes: Set[str]) -> MacCount:
    """``count`` with each node's precision set to what onnxruntime runs: int8 for the nodes in
    ``int8_nodes``, fp32 otherwise."""
    return MacCount([NodeMacs(n.name, n.op, "int8" if n.name in int8_nodes else "fp32", n.macs)
                     for n in count.nodes], count.input_hw, count.output_hw)
