"""Where an onnxruntime session's time goes: per-node kernel times against each node's MACs.

    from confbench.models.ort_profile import profile_nodes, by_kind
    nodes, run_s = profile_nodes("confbench/models/lgc.onnx", feeds, threads=1)
    for kind, (seconds, macs, count) in by_kind(nodes).items(): ...

:func:`profile_nodes` builds a session with the settings of every confbench session
(:func:`confbench.models.sessions.session_options`, ``per_call_arena`` on and never shrunk) plus
onnxruntime's profiler, runs ``feeds`` once to warm up and ``runs`` more times, and returns the
kernel times of the last run (which reuses the warm-up run's memory: the times exclude the
first-touch page faults that a call on fresh memory pays; the difference to a method's CPU time
is that cost and the Python around the session), each named
back to the node of the model file it comes from (onnxruntime renames what it fuses: an NCHWc
convolution is named after its output, ``<tensor>_nchwc``, with any fused activation in front;
a fused integer node ``<name>_token_<n>``). The MACs of each counted node are those of
:func:`confbench.models.flops.count_macs` at the feeds' size (the useful work of the model file:
the output channels that onnxruntime's NCHWc layout pads up to its block size are not counted).

Times are wall-clock seconds per node as onnxruntime's profiler records them (on a shared machine
they include waiting for a core); MACs are counts, GMAC/s = MACs / seconds / 1e9.
"""
from __future__ import annotations

import json
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Tuple

from .flops import COUNTED_OPS, count_macs

#: operators onnxruntime fuses into the convolution before them (walked back to name the origin)
_FUSED_AFTER = ("Relu", "Sigmoid", "Clip", "LeakyRelu", "Tanh", "Add", "Sum")


@dataclass
class NodeTime:
    """One kernel of the optimised graph in the last profiled run."""

    name: str      #: onnxruntime's node name
    op: str        #: onnxruntime's operator (``Conv`` for an NCHWc convolution)
    origin: str    #: the counted node of the model file it computes, or "" (e.g. a Reorder)
    kind: str      #: :func:`node_kind` of the origin, else ``op``
    seconds: float
    macs: int      #: MACs of ``origin`` (0 for an uncounted node)


def node_kind(node, inits) -> str:
    """A label grouping counted nodes by what decides their speed: operator, kernel size, and
    whether the input or output has at most 4 channels (a first layer or a prediction head, whose
    few channels leave most lanes of a 16-channel NCHWc block idle)."""
    if node.op_type not in ("Conv", "ConvTranspose") or node.input[1] not in inits:
        return node.op_type
    w = inits[node.input[1]].dims  # Conv (Cout, Cin/g, k...), ConvTranspose (Cin, Cout/g, k...)
    cout, cin = (w[0], w[1]) if node.op_type == "Conv" else (w[1], w[0])
    label = f"{node.op_type} {'x'.join(str(k) for k in w[2:])}"
    if cin <= 4:
        label += ", Cin <= 4"
    if cout <= 4:
        label += ", Cout <= 4"
    return label


def _origin_finder(model, counted):
    """fn(onnxruntime node name) -> name of the counted node it computes, or ""."""
    producer = {o: n for n in model.graph.node for o in n.output}

    def find(name: str) -> str:
        name = name.split("_token_")[0]
        if name in counted:
            return name
        tensor = name[:-len("_nchwc")] if name.endswith("_nchwc") else name
        node = producer.get(tensor)
        while node is not None and node.name not in counted and node.op_type in _FUSED_AFTER:
            node = producer.get(node.input[0])
        return node.name if node is not None and node.name in counted else ""

    return find


def profile_nodes(path, feeds: dict, threads: int = 1, runs: int = 1) -> Tuple[List[NodeTime], float, float]:
    """(kernel times of the last of ``runs`` profiled runs, that run's wall seconds, the process
    CPU seconds of that run) for the model file ``path`` on ``feeds`` ({input name: float32
    array}), after one warm-up run. At one thread, CPU / wall is the share of the run the
    process had a core for (the profiler's wall times scaled by it estimate CPU time per kernel)."""
    import onnx
    import onnxruntime as ort

    from .sessions import session_options

    path = Path(path)
    model = onnx.load(str(path))
    inits = {i.name: i for i in model.graph.initializer}
    first = next(v for v in feeds.values() if v.ndim == 4)
    count = count_macs(model, first.shape[2], first.shape[3], batch=first.shape[0],
                       sizes={k: v.shape for k, v in feeds.items()})
    macs = {n.name: n.macs for n in count.nodes}
    kinds = {n.name: node_kind(n, inits) for n in model.graph.node if n.op_type in COUNTED_OPS}
    find = _origin_finder(model, macs)
    with tempfile.TemporaryDirectory() as tmp:
        sess = ort.InferenceSession(str(path), session_options(threads, os.path.join(tmp, "prof"), per_call_arena=True),
                                    providers=["CPUExecutionProvider"])
        for _ in range(1 + max(1, int(runs))):
            c0, t0 = time.process_time(), time.perf_counter()
            sess.run(None, feeds)
            cpu, wall = time.process_time() - c0, time.perf_counter() - t0
        events = json.loads(Path(sess.end_profiling()).read_text())
    last = max((e for e in events if e.get("cat") == "Session" and e.get("name") == "model_run"),
               key=lambda e: e["ts"])
    out = []
    for e in events:
        if e.get("cat") != "Node" or not e["name"].endswith("_kernel_time") or e["ts"] < last["ts"]:
            continue
        name = e["name"][:-len("_kernel_time")]
        op = e["args"]["op_name"]
        origin = find(name)
        out.append(NodeTime(name, op, origin, kinds.get(origin, op), e["dur"] / 1e6, macs.get(origin, 0)))
    return out, last["dur"] / 1e6, cpu * (last["dur"] / 1e6) / wall


def by_kind(nodes: List[NodeTime]) -> Dict[str, Tuple[float, int, int]]:
    """{kind: (seconds, MACs, nodes)} summed over ``nodes``, the most time first."""
    acc: Dict[str, list] = {}
    for n in nodes:
        a = acc.setdefault(n.kind, [0.0, 0, 0])
        a[0] += n.seconds
        a[1] += n.macs
        a[2] += 1
    return {k: tuple(v) for k, v in sorted(acc.items(), key=lambda kv: -kv[1][0])}
