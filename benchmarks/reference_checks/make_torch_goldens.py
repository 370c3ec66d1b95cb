"""Golden outputs of the torch baselines (baselines/), for tests/test_torch_goldens.py: what CI
checks without torch.

* models: baselines/models.py's CCNN, LGC and OTB (torch), loaded with the weights of the ONNX
  models confbench ships (confbench/models/{ccnn,lgc,otb}.onnx: their initializers are the torch
  state dicts, loaded strictly), run on small seeded inputs at another size than the export
  example. CI runs the shipped ONNX on the same inputs and must get the torch outputs. The same
  torch models re-exported here by baselines/export.py are checked against them too (recorded).
* sednet head: baselines/sednet_head.py's torch head (torch.manual_seed(1)), its state dict, the
  feature-scale folding and the torch forward on seeded features (the ONNX is built in CI from
  the state dict by onnx_from_state, which needs no torch).
* sednet loss: baselines/sednet_head.sednet_loss (torch) on seeded inputs; CI computes the numpy
  brute force of the paper's loss on the same inputs.

Usage (torch only here, never in the tests):
    python -m venv --system-site-packages /tmp/torchenv && /tmp/torchenv/bin/pip install torch
    PYTHONPATH=. /tmp/torchenv/bin/python benchmarks/reference_checks/make_torch_goldens.py
"""
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch
from onnx import numpy_helper

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from baselines.export import export_model  # noqa: E402
from baselines.models import CCNN, LGC, OTB  # noqa: E402
from baselines.sednet_head import build_model, sednet_loss  # noqa: E402

GOLD = ROOT / "tests" / "golden" / "baselines_torch"
torch.set_num_threads(1)
H, W = 32, 48                   # multiples of 16 (LGC, OTB); the export example is another size


def inputs(seed=2):
    rng = np.random.default_rng(seed)
    d = (rng.random((1, 1, H, W)) * 60).astype(np.float32)
    d[0, 0, 5:9, 7:15] = 0.0    # an invalid patch, as the runtime feeds (NaN -> 0)
    rgb = rng.integers(0, 256, (1, 3, H, W)).astype(np.float32)  # stored as uint8
    return d, rgb


def run_onnx(path, name, d, rgb):
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    s = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    feed = {"disparity": d}
    if name == "lgc":
        feed["left_image"] = rgb
    return s.run(None, feed)[0]


out, notes = {}, []
d, rgb = inputs()
out["disparity"], out["left_image"] = d, rgb.astype(np.uint8)
for name, cls in (("ccnn", CCNN), ("lgc", LGC), ("otb", OTB)):
    shipped = ROOT / "confbench" / "models" / f"{name}.onnx"
    init = {i.name: numpy_helper.to_array(i) for i in onnx.load(str(shipped)).graph.initializer}
    m = cls().eval()
    m.load_state_dict({k: torch.from_numpy(init[k].copy()) for k in m.state_dict()}, strict=True)
    with torch.no_grad():
        ref = (m(torch.from_numpy(d), torch.from_numpy(rgb)) if name == "lgc" else m(torch.from_numpy(d))).numpy()
    out[f"torch_{name}"] = ref
    with tempfile.TemporaryDirectory() as tmp:
        again = run_onnx(export_model(m, name, Path(tmp) / f"{name}.onnx"), name, d, rgb)
    shipped_out = run_onnx(shipped, name, d, rgb)
    notes.append(f"{name}: torch output {ref.shape}; shipped ONNX max |diff| {np.abs(shipped_out - ref).max():.2e}, "
                 f"re-exported ONNX max |diff| {np.abs(again - ref).max():.2e}")

torch.manual_seed(1)
head = build_model().eval()
state = {k: v.numpy().copy() for k, v in head.state_dict().items()}
rng = np.random.default_rng(0)
feats = (rng.random((6, 13, 17)) ** 4 * 0.05).astype(np.float32)
scale = 192.0
with torch.no_grad():
    ref = head(torch.from_numpy(feats.reshape(6, -1).T.copy() * np.float32(scale))).numpy()
out.update({f"sednet_state_{k}": v for k, v in state.items()})
out.update(sednet_feats=feats, sednet_scale=np.float64(scale), sednet_torch_log_sigma=ref)

rng = np.random.default_rng(4)
n = 120
gt = rng.uniform(1, 100, n)
disps = gt[:, None] + rng.standard_t(2, (n, 4)) * np.array([3.0, 2.0, 1.0, 0.5])
log_s = rng.normal(0, 1, (n, 4))
loss, parts = sednet_loss(torch.tensor(log_s), torch.tensor(disps), torch.tensor(gt))
out.update(loss_gt=gt, loss_disps=disps, loss_log_sigma=log_s, loss_torch=np.float64(float(loss)))

GOLD.mkdir(parents=True, exist_ok=True)
np.savez_compressed(GOLD / "golden.npz", **out)
commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True,
                       text=True).stdout.strip()
(GOLD / "PROVENANCE.md").write_text(f"""# Golden outputs of the torch baselines

Produced by `benchmarks/reference_checks/make_torch_goldens.py` (its docstring has the command) on
confbench commit {commit}{' (with uncommitted changes outside these files)' if dirty else ''}; checked by
`tests/test_torch_goldens.py`, which needs no torch.

- models: baselines/models.py `CCNN`, `LGC`, `OTB` with the weights of the shipped
  `confbench/models/{{ccnn,lgc,otb}}.onnx` (initializer = state-dict entry, strict load), on a seeded
  {H} x {W} disparity (numpy seed 2, x 60, a zero patch) and RGB image (integers 0-255, stored as uint8). Keys `disparity`,
  `left_image`, `torch_<name>`.
{chr(10).join('  - ' + s for s in notes)}
- sednet head: `build_model()` after `torch.manual_seed(1)`, state dict `sednet_state_<key>`, features
  `sednet_feats` (numpy seed 0), feature scale `sednet_scale`, torch forward on features x scale
  `sednet_torch_log_sigma` ((H*W) x 4).
- sednet loss: `sednet_loss(log_sigma, disps, gt)` on numpy seed 4 inputs (`loss_*`), value `loss_torch`.
- versions: Python {platform.python_version()}, torch {torch.__version__}, numpy {np.__version__}, onnx {onnx.__version__},
  onnxruntime {ort.__version__}; {platform.machine()}
""")
print((GOLD / "PROVENANCE.md").read_text())
print("golden.npz", (GOLD / "golden.npz").stat().st_size, "bytes")
