"""Export trained baselines to ONNX (dynamic H, W; opset 17) with a JSON provenance sidecar.

Usage::

    python -m baselines.export ccnn --checkpoint baselines/checkpoints/ccnn.pt
    # -> confbench/models/ccnn.onnx + confbench/models/ccnn.json

Graph conventions (read by confbench/methods/onnx_models.py from the sidecar):

* ``ccnn``: input ``disparity`` (N,1,H,W) raw pixels (the graph divides by 255),
  valid convolutions -> output (N,1,H-8,W-8); the runtime zero-pads by 4 (``pad``).
* ``lgc``: inputs ``disparity`` (N,1,H,W) px and ``left_image`` (N,3,H,W) RGB 0-255,
  H, W multiples of 16 (``multiple``); output (N,1,H,W).
* ``otb``: input ``disparity`` (N,1,H,W) px, H, W multiples of 16; output (N,1,H,W).

All outputs are ``confidence`` in [0, 1] (sigmoid inside the graph).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import torch

from confbench.errors import TRUST_FLAG, ConfbenchError
from confbench.io.checkpoint import load_checkpoint as safe_load

from confbench.training.export import SPEC, export_model  # noqa: F401  (one implementation)
from confbench.training.models import CCNN, LGC, OTB

ROOT = Path(__file__).resolve().parents[1]
MODELS_DIR = ROOT / "confbench" / "models"

PAPER = {
    "ccnn": "KITTI 2012 frames 0-19 (AD-CENSUS input), SGD lr 0.003 (/10 at epoch 10), 14 epochs, batch 64 "
            "(the official checkpoint is at iteration 595140)",
    "lgc": "KITTI 2012 frames 0-19; ConfNet and fusion trained 14 epochs each (SGD lr 0.003), fusion with "
           "local and global nets frozen",
    "otb": "self-supervised on the test sequence / KITTI raw (proxy labels), SGD",
}

DEVIATIONS = {
    "ccnn": ["trained on Middlebury 2001-2006, SceneFlow/FlyingThings3D and TartanAir frames, not KITTI 2012",
             "input disparity OpenCV SGBM, not AD-CENSUS",
             "Adam lr 1e-3 instead of SGD lr 0.003; a few minutes of CPU training, far fewer iterations than the paper"],
    "lgc": ["same training-data / SGBM deviations as ccnn",
            "ConfNet trained on 128x128 crops, batch 2, Adam 1e-4; fusion trained fully convolutionally on crops "
            "(equivalent to 9x9 patches), Adam 1e-4; a few minutes of CPU training",
            "local network = confbench's own CCNN (which divides by 255 internally)"],
    "otb": ["trained offline on the training frames (not online/self-adapting on the test data)",
            "proxy cues P = texture*agreement*uniqueness, Q = (1-texture)(1-agreement)",
            "Adam lr 1e-4, 128x128 crops, batch 2, a few minutes of CPU training",
            "the first 511 iterations used a texture cue whose 3x3 SSIM means counted zeros outside the image "
            "(1-px image border only); the resumed iterations average inside the image, as the reference"],
}


def load_checkpoint(name: str, path: Path, trust: bool = False):
    """The model ``name`` with the weights of the training checkpoint ``path`` (``baselines.train``),
    and the checkpoint; read without running code from it unless ``trust``."""
    ck = safe_load(path, trust=trust, backend="torch")
    m = {"ccnn": CCNN, "lgc": LGC, "otb": OTB}[name]()
    m.load_state_dict(ck["state"])
    return m, ck


def write_sidecar(name: str, onnx_path: Path, ck: dict, opset: int = 17, trust: bool = False) -> dict:
    tr, meta = ck["train"], ck["meta"]
    side = {
        "name": name,
        "architecture": {"ccnn": "CCNN", "lgc": "LGC-Net (CCNN + ConfNet + late fusion)", "otb": "OTB U-Net"}[name],
        **{k: v for k, v in SPEC[name].items()},
        "outputs": ["confidence"],
        "output": "sigmoid confidence in [0, 1], higher = more likely |d - GT| <= 3 px",
        "trained_on": meta["frames"],
        "not_trained_on": "KITTI 2012, KITTI 2015, MiddEval3 (kept for evaluation)",
        "input_disparity": {"method": "OpenCV StereoSGBM on grayscale images (baselines/data.py)",
                            "params": meta["sgbm"], "num_disparities": meta["ndisp"],
                            "invalid": "NaN, filled with 0 before the network"},
        "labels": ("|d - GT| <= 3 px on pixels with valid GT and valid SGBM" if name != "otb" else
                   "proxy: P = texture*agreement*uniqueness, Q = (1-texture)(1-agreement); "
                   "sigmoid CE on P(1-Q) weighted by P+Q"),
        "iterations": tr["iteration"], "stage_iterations": tr.get("stage_iters", {}),
        "training_minutes": round(tr["elapsed_s"] / 60.0, 2),
        "final_training_loss": tr.get("final_loss_ema"),
        "final_training_loss_note": "exponential moving average (0.98) of the batch loss at the end",
        "paper_training": PAPER[name], "deviations": DEVIATIONS[name],
        "opset": opset, "torch": torch.__version__, "checkpoint_trusted": bool(trust),
        "sha256": hashlib.sha256(onnx_path.read_bytes()).hexdigest(),
    }
    onnx_path.with_suffix(".json").write_text(json.dumps(side, indent=2) + "\n")
    return side


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m baselines.export")
    ap.add_argument("model", choices=["ccnn", "lgc", "otb"])
    ap.add_argument("--checkpoint", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument(TRUST_FLAG, action="store_true", help="load the checkpoint with torch.load(weights_only=False), "
                                                          "running its pickle: only a file you trust (recorded)")
    a = ap.parse_args(argv)
    out = a.out or MODELS_DIR / f"{a.model}.onnx"
    try:
        m, ck = load_checkpoint(a.model, a.checkpoint, trust=a.trust_checkpoint)
    except ConfbenchError as exc:
        print(f"export: error: {exc}", file=sys.stderr)
        return 1
    export_model(m, a.model, out)
    side = write_sidecar(a.model, out, ck, trust=a.trust_checkpoint)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB, sha256 {side['sha256'][:16]}..., "
          f"{side['iterations']} iterations)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
