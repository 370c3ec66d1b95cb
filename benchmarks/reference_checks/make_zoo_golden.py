"""Golden of the ``stereo_matching`` (PyPI 0.2.0) ONNX route, for tests/test_torch_goldens.py: the
library's own ``export_onnx`` and its documented input (ImageNet-normalised RGB, CREStereoConfig's
mean/std) against ``confbench predict``'s StereoNet(preset="generic", normalize="imagenet").

A real CREStereo export is about 20 MB, so the network here is a small seeded stand-in with the
library's forward signature (``forward(left, right) -> (B, H, W)``, two 3x3 convolutions over the
concatenated images: the output depends on both views and on position, so a wrong normalisation,
channel order, padding split or resize shows). The geometry checked is the one
tests/test_zoo_stereo_matching.py checks with the real CREStereo: native size; an image smaller
than the model replicate-padded, split evenly, cropped back; a larger image resized bilinearly
with the disparity scaled by w / W.

Usage (torch and stereo_matching only here, never in the tests):
    /tmp/torchenv/bin/pip install --no-deps stereo_matching==0.2.0 einops huggingface-hub
    PYTHONPATH=. /tmp/torchenv/bin/python benchmarks/reference_checks/make_zoo_golden.py
"""
import platform
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import cv2
import numpy as np
import torch
from stereo_matching.export import export_onnx
from stereo_matching.models.crestereo.configuration_crestereo import CREStereoConfig

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
GOLD = ROOT / "tests" / "golden" / "zoo_stereo_matching"
H, W = 32, 64                                  # the export's fixed size
CASES = [(32, 64, "native"), (25, 60, "pad"), (48, 100, "resize")]


class StandIn(torch.nn.Module):
    def __init__(self):
        super().__init__()
        torch.manual_seed(0)
        self.a = torch.nn.Conv2d(6, 4, 3, padding=1)
        self.b = torch.nn.Conv2d(4, 1, 3, padding=1)

    def forward(self, left, right):
        return 8 * torch.sigmoid(self.b(torch.tanh(self.a(torch.cat([left, right], 1)))))[:, 0]


def pair(h, w, k):
    """A smooth, asymmetric RGB pair (uint8), right = left shifted by 4 px."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    base = 127 + 60 * np.sin(xx / 5.0 + k) * np.cos(yy / 7.0) + 0.5 * xx - 0.3 * yy
    left = np.clip(np.stack([base, np.roll(base, 3, axis=0), 255 - base], -1), 0, 255).astype(np.uint8)
    return left, np.roll(left, -4, axis=1)


cfg = CREStereoConfig()
mean, std = np.asarray(cfg.mean, np.float32), np.asarray(cfg.std, np.float32)
model = StandIn().eval()


def forward(left, right):
    def t(img):
        return torch.from_numpy(((img.astype(np.float32) / 255.0 - mean) / std).transpose(2, 0, 1)[None].copy())

    with torch.no_grad():
        return model(t(left), t(right))[0].numpy()


GOLD.mkdir(parents=True, exist_ok=True)
export_onnx(model, GOLD / "standin.onnx", input_height=H, input_width=W)
out = {}
for h, w, mode in CASES:
    left, right = pair(h, w, k=h)
    if mode == "native":
        want = forward(left, right)
    elif mode == "pad":
        t, l = (H - h) // 2, (W - w) // 2
        pad = lambda im: cv2.copyMakeBorder(im, t, H - h - t, l, W - w - l, cv2.BORDER_REPLICATE)  # noqa: E731
        want = forward(pad(left), pad(right))[t:t + h, l:l + w]
    else:
        rs = lambda im: cv2.resize(im, (W, H), interpolation=cv2.INTER_LINEAR)  # noqa: E731
        want = cv2.resize(forward(rs(left), rs(right)), (w, h), interpolation=cv2.INTER_LINEAR) * np.float32(w / W)
    out[f"{mode}_left"], out[f"{mode}_right"], out[f"{mode}_torch"] = left, right, want.astype(np.float32)
np.savez_compressed(GOLD / "golden.npz", **out)
commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
(GOLD / "PROVENANCE.md").write_text(f"""# Golden of the stereo_matching ONNX route

Produced by `benchmarks/reference_checks/make_zoo_golden.py` (its docstring has the command and why
the network is a stand-in) on confbench commit {commit}; checked by
`tests/test_torch_goldens.py::test_stereo_matching_export_through_confbench_predict`, without torch.

- `standin.onnx`: written by stereo_matching's own `export_onnx(model, path, input_height={H},
  input_width={W})` (inputs `left_values`, `right_values`, output `disparity` B x H x W), of a seeded
  two-convolution stand-in (torch.manual_seed(0)) with the library's forward signature.
- `golden.npz`: per case (`native` 32x64, `pad` 25x60, `resize` 48x100) the uint8 RGB pair
  `<case>_left`, `<case>_right` and `<case>_torch`, the torch forward on the library's documented
  input (ImageNet mean/std of CREStereoConfig: {cfg.mean} / {cfg.std}) with the geometry of
  tests/test_zoo_stereo_matching.py (replicate padding split evenly then cropped; bilinear resize,
  disparity x w / {W}).
- versions: Python {platform.python_version()}, torch {torch.__version__}, stereo_matching {version("stereo_matching")},
  onnx {version("onnx")}, numpy {np.__version__}, opencv {cv2.__version__}; {platform.machine()}
""")
print((GOLD / "PROVENANCE.md").read_text())
for f in GOLD.iterdir():
    print(f.name, f.stat().st_size)
