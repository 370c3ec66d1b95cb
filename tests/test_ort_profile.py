"""Per-node profile of onnxruntime sessions (confbench/models/ort_profile.py): every counted node of
the model file is found once in the profiled kernels, with its MACs, and the kinds add up."""
import numpy as np
import pytest

import onnxruntime  # noqa: F401  (core)
import onnx  # noqa: F401  (the dev extra: a missing one fails, never skips)

from confbench.methods import onnx_models as om  # noqa: E402
from confbench.models.flops import count_macs  # noqa: E402
from confbench.models.ort_profile import by_kind, profile_nodes  # noqa: E402


@pytest.mark.parametrize("name", ["ccnn", "lgc", "otb"])
def test_every_counted_node_is_profiled_once(name):
    rng = np.random.default_rng(0)
    h, w = (40, 56) if name == "ccnn" else (32, 48)
    feeds = {"disparity": (rng.random((1, 1, h, w)) * 50).astype(np.float32)}
    if name == "lgc":
        feeds["left_image"] = (rng.random((1, 3, h, w)) * 255).astype(np.float32)
    nodes, run_s, cpu_s = profile_nodes(om.default_model_path(name), feeds, threads=1)
    counted = count_macs(om.default_model_path(name), h, w)
    origins = [n.origin for n in nodes if n.origin]
    assert sorted(origins) == sorted(n.name for n in counted.nodes)
    assert sum(n.macs for n in nodes) == counted.total
    assert run_s > 0 and cpu_s > 0 and all(n.seconds >= 0 for n in nodes)
    kinds = by_kind(nodes)
    assert sum(v[2] for v in kinds.values()) == len(nodes)
    assert sum(v[1] for v in kinds.values()) == counted.total
    assert "Conv 3x3" in kinds and kinds["Conv 3x3"][1] > 0.8 * counted.total
