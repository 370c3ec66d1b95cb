"""SEDNet's uncertainty head: torch definition, SEDNet's loss, training on SGBM stacks, ONNX export.

Usage (from the repository root)::

    python -m baselines.sednet_head train --minutes 10     # resumes from the checkpoint
    python -m baselines.sednet_head export                 # -> confbench/models/sednet_head.{onnx,json}
    python -m baselines.sednet_head evaluate               # AUC per frame vs random / optimal

This module needs torch (the ``baselines`` extra) for training; the ONNX graph
is written with the ``onnx`` helper API (no torch exporter / onnxscript
needed). The confbench runtime never imports it.

Architecture and loss follow lly00412/SEDNet (``models/gwcnet.py``
``UncertaintyDecoder`` and ``models/loss.py`` ``UC_loss``; read, not copied):

* features: :func:`confbench.methods.sednet.sednet_features` (the runtime's
  own function, so training and inference share one definition): the six
  squared pairwise differences of the four stack levels, each divided by
  ``maxdisp`` = 192; SEDNet's list order is coarsest first, the
  full-resolution (evaluated) disparity last;
* MLP Linear(6,12)–ELU–Dropout(0.2)–Linear(12,6)–ELU–Dropout(0.2)–Linear(6,4)
  giving log σ for each list position (σ in pixels);
* loss per position k (disparity of that level, weights 0.5, 0.5, 0.7, 1.0 as
  SEDNet): Laplace NLL |d_k − GT| / σ_k + log σ_k on the inliers
  (| EPE − mean(EPE) | < 3 std(EPE)) plus KL(p_EPE ‖ p_σ) between soft
  histograms over 11 bins centred at mean(EPE) + b · std(EPE),
  b = logspace(0, log10 6, 11) − 1, soft assignment softmax over bins of
  10 · exp(−(x − c)² / 5);
* Adam. SEDNet's scripts use lr 1e-4 (``--lr 0.0001``; its shipped SceneFlow
  checkpoint folder is named ``...-lr1e-3``); we use 1e-3 by default (a
  small MLP trained from scratch on a few frames; ``--lr`` changes it).

Training frames: :data:`baselines.data.TRAIN_FRAMES` (Middlebury 2001–2006,
SceneFlow / FlyingThings3D, TartanAir from ../shared/data); KITTI and
MiddEval3 are kept for evaluation. Valid training pixels: 0 < GT < maxdisp
(SEDNet's mask) and a finite full-resolution disparity. Each iteration uses
one frame (SEDNet's histograms and inlier statistics are per batch) and a
random subset of its pixels.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from pathlib import Path
from typing import List, Optional, Tuple

import numpy as np

from confbench.errors import TRUST_FLAG, ConfbenchError
from confbench.io.checkpoint import load_checkpoint

ROOT = Path(__file__).resolve().parents[1]
CACHE_DIR = ROOT / "baselines" / "data_cache"
CKPT_DIR = ROOT / "baselines" / "checkpoints"
CKPT = CKPT_DIR / "sednet_head.pt"
MODEL_OUT = ROOT / "confbench" / "models" / "sednet_head.onnx"

# the model, SEDNet's loss, the feature preconditioning and the ONNX writer: one implementation, in
# the package (confbench train sednet-head uses them on any dataset)
from confbench.training.sednet_head import (  # noqa: E402,F401
    FEATURE_SCALE, INLIER_STD, MAXDISP, N_BINS, PIXELS_PER_ITER, SCALE_WEIGHTS, build_model,
    fold_feature_scale, log_bins, onnx_from_state, sednet_loss, soft_histograms)

DEFAULT_LR = 1e-3
SEED = 0
#: SGBM input for the stacks: the runtime's matcher name and parameters
INPUT_METHOD = "sgbm"


def _torch():
    import torch

    return torch


# ----------------------------------------------------------------------------- data
def compute_stack(left: np.ndarray, right: np.ndarray, ndisp: int) -> Tuple[np.ndarray, str]:
    """The (4, H, W) SGBM stack of a training frame, by the runtime's matcher.

    Returns ``(stack, how)``: ``how`` names the function used (recorded in the
    model's sidecar), so training and runtime stacks share one definition.
    """
    from confbench.inputs.matchers import compute_matcher

    res = compute_matcher(INPUT_METHOD, left, right, ndisp=ndisp, with_stack=True)
    return np.asarray(res.stack, np.float32), \
        f"confbench.inputs.matchers.compute_matcher('{INPUT_METHOD}', ndisp=<frame ndisp>, with_stack=True)"


def _cache_path(name: str, ndisp: int) -> Path:
    return CACHE_DIR / f"sednet_stack__{name.replace('/', '__')}__{INPUT_METHOD}{ndisp}.npz"


def load_training_data(shared: Optional[Path] = None, maxdisp: float = MAXDISP,
                       verbose: bool = True) -> Tuple[List[dict], str]:
    """Per training frame: features (N, 6), level disparities (N, 4, SEDNet order), GT (N,).

    Stacks are cached under ``baselines/data_cache/`` (gitignored).
    """
    from baselines.data import load_training_frames
    from confbench.methods.sednet import SEDNET_ORDER, sednet_features

    frames = load_training_frames(shared, with_sgbm=False)
    CACHE_DIR.mkdir(parents=True, exist_ok=True)
    out, how = [], ""
    for fr in frames:
        cp = _cache_path(fr.name, fr.ndisp)
        if cp.exists():
            z = np.load(cp, allow_pickle=False)
            stack, how = z["stack"], str(z["how"])
        else:
            t0 = time.time()
            stack, how = compute_stack(fr.left, fr.right, fr.ndisp)
            np.savez_compressed(cp, stack=stack, how=np.array(how))
            if verbose:
                print(f"  stack {fr.name}: {stack.shape} in {time.time() - t0:.1f}s", flush=True)
        feats, invalid = sednet_features(stack, maxdisp=maxdisp, nan_policy="fill")
        ref = np.where(np.isfinite(stack[0]), stack[0], 0)
        levels = np.where(np.isfinite(stack), stack, ref[None])[list(SEDNET_ORDER)]
        gt = fr.gt
        valid = ~invalid & np.isfinite(gt) & (gt > 0) & (gt < maxdisp)
        out.append({"name": fr.name, "features": feats[:, valid].T.copy(),
                    "disps": levels[:, valid].T.astype(np.float32), "gt": gt[valid].astype(np.float32),
                    "ndisp": fr.ndisp, "shape": list(gt.shape)})
        if verbose:
            e = np.abs(stack[0][valid] - gt[valid])
            print(f"  {fr.name}: {valid.sum()} px, EPE {e.mean():.2f}", flush=True)
    return out, how


# ----------------------------------------------------------------------------- training
def train(minutes: float, lr: float = DEFAULT_LR, ckpt: Path = CKPT, fresh: bool = False,
          pixels: int = PIXELS_PER_ITER, shared: Optional[Path] = None, max_iters: Optional[int] = None,
          feature_scale: float = FEATURE_SCALE, trust: bool = False):
    """Train for ``minutes`` of wall time (resuming ``ckpt`` unless ``fresh``); saves every 30 s.

    The checkpoint resumed is read without running code from it unless ``trust``
    (``--trust-checkpoint``, then recorded as ``config["trusted_checkpoint"]``).

    ``feature_scale`` preconditions the first layer: SEDNet's features
    ((a - b) / maxdisp)^2 are ~1e-5 for 1-px disagreements, so the network is
    trained on features * feature_scale (default maxdisp: squared pixel
    differences / maxdisp, ~1 for a 14-px disagreement) and :func:`export` folds the factor into fc1's weights,
    giving exactly SEDNet's architecture on SEDNet's features.
    """
    torch = _torch()
    torch.set_num_threads(1)
    ck = load_checkpoint(ckpt, trust=trust, backend="torch") if ckpt.exists() and not fresh else None
    data, how = load_training_data(shared)
    model = build_model()
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    state = {"iteration": 0, "history": [], "seconds": 0.0}
    rng = np.random.default_rng(SEED)
    torch.manual_seed(SEED)
    trusted = bool(trust)
    if ck is not None:
        trusted = trusted or bool(ck["config"].get("trusted_checkpoint"))
        feature_scale = ck["config"].get("feature_scale", 1.0)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        for g in opt.param_groups:
            g["lr"] = lr
        state = ck["state"]
        state.setdefault("lr_schedule", [[0, ck["config"]["lr"]]])
        rng.bit_generator.state = ck["numpy_rng"]
        torch.set_rng_state(ck["torch_rng"])
        print(f"resumed {ckpt} at iteration {state['iteration']}", flush=True)
    sched = state.setdefault("lr_schedule", [])
    if not sched or sched[-1][1] != lr:
        sched.append([state["iteration"], lr])
    tensors = [(torch.from_numpy(d["features"] * np.float32(feature_scale)), torch.from_numpy(d["disps"]),
                torch.from_numpy(d["gt"])) for d in data]
    bins = log_bins()
    model.train()

    def save():
        ckpt.parent.mkdir(parents=True, exist_ok=True)
        tmp = ckpt.with_suffix(".tmp")
        torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "state": state,
                    "numpy_rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
                    "config": {"lr": lr, "pixels": pixels, "maxdisp": MAXDISP, "input": how,
                               "feature_scale": float(feature_scale), "trusted_checkpoint": trusted,
                               "frames": [d["name"] for d in data]}}, tmp)
        tmp.replace(ckpt)

    t_end = time.time() + minutes * 60
    t_save = time.time() + 30
    t_start = time.time()
    run_loss, n = 0.0, 0
    while time.time() < t_end and (max_iters is None or state["iteration"] < max_iters):
        i = int(rng.integers(len(tensors)))
        f, d, g = tensors[i]
        if len(g) > pixels:
            idx = torch.from_numpy(rng.integers(0, len(g), pixels))
            f, d, g = f[idx], d[idx], g[idx]
        loss, st = sednet_loss(model(f), d, g, bins)
        opt.zero_grad()
        if not math.isfinite(st["loss"]):
            state["skipped_nonfinite"] = state.get("skipped_nonfinite", 0) + 1
            state["iteration"] += 1
            continue
        loss.backward()
        opt.step()
        state["iteration"] += 1
        run_loss += st["loss"]
        n += 1
        if state["iteration"] % 200 == 0:
            state["history"].append([state["iteration"], run_loss / n])
            print(f"iter {state['iteration']}: loss {run_loss / n:.4f}", flush=True)
            run_loss, n = 0.0, 0
        if time.time() > t_save:
            state["seconds"] += time.time() - t_start
            t_start = time.time()
            save()
            t_save = time.time() + 30
    state["seconds"] += time.time() - t_start
    # final loss: full-data loss in eval mode (no dropout), mean over frames
    model.eval()
    with torch.no_grad():
        fl = [sednet_loss(model(f), d, g, bins)[1]["loss"] for f, d, g in tensors]
    state["final_loss"] = float(np.mean(fl))
    state["final_loss_per_frame"] = {d["name"]: float(v) for d, v in zip(data, fl)}
    save()
    print(f"done: {state['iteration']} iterations, final loss (eval mode, all pixels, mean over frames) "
          f"{state['final_loss']:.4f}", flush=True)
    return state


# ----------------------------------------------------------------------------- export
def export(ckpt: Path = CKPT, out: Path = MODEL_OUT, trust: bool = False) -> dict:
    """Export the checkpoint to ONNX plus a JSON sidecar; returns the sidecar dict. The checkpoint
    is read without running code from it unless ``trust`` (recorded as ``checkpoint_trusted``)."""
    ck = load_checkpoint(ckpt, trust=trust, backend="torch")
    onnx_from_state(fold_feature_scale(ck["model"], ck["config"].get("feature_scale", 1.0)), out)
    sha = hashlib.sha256(out.read_bytes()).hexdigest()
    st, cfg = ck["state"], ck["config"]
    meta = {
        "model": out.name,
        "sha256": sha,
        "provenance": "architecture and loss of SEDNet (Chen, Li, Wang, Kuang, Brown, Ramamoorthi, "
                      "Stewart: 'Learning the Distribution of Errors in Stereo Matching for Joint "
                      "Disparity and Uncertainty Estimation', CVPR 2023; code lly00412/SEDNet, "
                      "UncertaintyDecoder / UC_loss); weights trained by confbench, "
                      "baselines/sednet_head.py",
        "input": {"name": "features", "shape": [1, 6, "H", "W"],
                  "definition": "confbench.methods.sednet.sednet_features: ((a-b)/maxdisp)^2 for stack "
                                "index pairs (3,2),(3,1),(3,0),(2,1),(2,0),(1,0)"},
        "output": {"name": "log_sigma", "shape": [1, 4, "H", "W"],
                   "definition": "natural log of sigma (pixels); channel k = SEDNet list position k "
                                 "(stack level 3-k); channel 3 = full resolution, used by confbench"},
        "maxdisp": cfg["maxdisp"],
        "input_method": cfg["input"],
        "input_method_params": "confbench.inputs.matchers defaults (SGBM mode '3way', block_size 5, "
                               "P1 = 8*3*25, P2 = 32*3*25, uniqueness 10, speckle 100/2, disp12MaxDiff 1, "
                               "preFilterCap 63), levels 1/2, 1/4, 1/8 via INTER_AREA downscaling, "
                               "NaN-aware bilinear upsampling x factor; training ndisp per frame = "
                               "baselines.data rule ceil16(1.05 max GT + 1) <= 256",
        "runtime_default_nan_policy": "lowest (chosen on the training frames: mean AUC/random 0.70 vs 0.78 "
                                      "for 'fill')",
        "training_frames": cfg["frames"],
        "training_pixels": "0 < GT < maxdisp and finite full-resolution disparity; coarser NaN levels "
                           "filled with the full-resolution value (nan_policy='fill')",
        "lr_schedule": st.get("lr_schedule", [[0, cfg["lr"]]]),
        "optimizer": f"Adam (lr per lr_schedule [start iteration, lr]), {cfg['pixels']} random pixels of one "
                     f"frame per iteration, "
                     f"torch.set_num_threads(1), seed {SEED}",
        "feature_scale": cfg.get("feature_scale", 1.0),
        "checkpoint_trusted": bool(trust or cfg.get("trusted_checkpoint")),
        "feature_scale_note": "trained on features * feature_scale; folded into fc1.weight at export, "
                              "so the ONNX model takes SEDNet's unscaled features",
        "iterations": st["iteration"],
        "training_seconds": round(st.get("seconds", 0.0), 1),
        "final_loss": st.get("final_loss"),
        "final_loss_definition": "SEDNet UC loss (weights 0.5,0.5,0.7,1.0 over the 4 positions) in eval "
                                 "mode on all valid pixels of each training frame, mean over frames",
        "final_loss_per_frame": st.get("final_loss_per_frame"),
        "loss_history": st.get("history", [])[-50:],
        "deviations": [
            "SEDNet trains the head jointly with GwcNet-gc's own four multi-scale predictions "
            "(end to end, SceneFlow then KITTI / VKITTI2); here the head alone is trained on fixed "
            "OpenCV SGBM stacks (full, 1/2, 1/4, 1/8 resolution, upsampled) of 12 small training frames",
            "Adam lr 1e-3 (then lower, see lr_schedule) instead of the paper's 1e-4 (small MLP trained "
            "from scratch)",
            "first-layer preconditioning during training (features * maxdisp, folded into the "
            "exported weights: same function class, faster convergence)",
            "one frame per iteration with a random subset of its pixels instead of 256x512 crops",
            "no disparity network loss (the disparities are fixed inputs)",
        ],
    }
    out.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n")
    print(f"wrote {out} (sha256 {sha[:16]}…) and {out.with_suffix('.json').name}", flush=True)
    return meta


# ----------------------------------------------------------------------------- evaluation
def density_auc(conf: np.ndarray, err: np.ndarray, steps: int = 20) -> float:
    """Density-EPE AUC (SEDNet preset: prefix means at k·N/steps, trapezoid dx=1/steps, ×100)."""
    order = np.argsort(-conf, kind="stable")
    cs = np.cumsum(err[order], dtype=np.float64)
    n = len(err)
    ks = (np.arange(1, steps + 1) * n) // steps
    curve = np.concatenate([[0.0], cs[ks - 1] / ks])
    return float(np.trapezoid(curve, dx=1.0 / steps) * 100) if hasattr(np, "trapezoid") \
        else float(np.trapz(curve, dx=1.0 / steps) * 100)


def evaluate(model: Path = MODEL_OUT, shared: Optional[Path] = None) -> None:
    """Print density-EPE AUC of sednet-head vs random and optimal on training + KITTI frames."""
    from baselines.data import DEFAULT_SHARED, load_training_frames, read_rgb
    from confbench.frame import Inputs
    from confbench.methods import get_method

    shared = Path(shared or DEFAULT_SHARED)
    rows = []
    for nan_policy in ("fill", "lowest"):
        m = get_method("sednet-head", model=str(model), nan_policy=nan_policy)
        items = []
        for fr in load_training_frames(shared, with_sgbm=False):
            z = np.load(_cache_path(fr.name, fr.ndisp))
            items.append((fr.name, z["stack"], fr.gt, "train"))
        for fid in ("000046_10", "000005_10"):
            k = shared / "kitti2015" / "training"
            import cv2
            left, right = read_rgb(k / "image_2" / f"{fid}.png"), read_rgb(k / "image_3" / f"{fid}.png")
            g = cv2.imread(str(k / "disp_occ_0" / f"{fid}.png"), cv2.IMREAD_UNCHANGED).astype(np.float32) / 256
            g[g <= 0] = np.nan
            stack, _ = compute_stack(left, right, None)  # KITTI has no ndisp: the runtime's width rule
            items.append((f"kitti2015/{fid}", stack, g, "eval"))
        for name, stack, gt, split in items:
            conf = m(Inputs(disparity=stack[0], stack=stack))
            valid = np.isfinite(gt) & np.isfinite(stack[0]) & (gt > 0) & (gt < MAXDISP)
            err = np.abs(stack[0] - gt)[valid]
            c = np.nan_to_num(conf[valid], nan=-np.inf)
            rnd = np.mean([density_auc(np.random.default_rng(s).random(err.size), err) for s in range(3)])
            # untrained reference: minus the sum of the six features (same NaN policy)
            from confbench.methods.sednet import sednet_features
            f, inv = sednet_features(stack, nan_policy=nan_policy)
            sumf = np.where(inv, -np.inf, -f.sum(0))[valid]
            rows.append((nan_policy, split, name, density_auc(c, err), density_auc(sumf, err), rnd,
                         density_auc(-err, err), float(err.mean())))
    print(f"{'policy':7s} {'split':5s} {'frame':40s} {'AUC':>7s} {'-sum f':>7s} {'random':>7s} {'opt':>7s} "
          f"{'EPE':>6s}")
    for r in rows:
        print(f"{r[0]:7s} {r[1]:5s} {r[2]:40s} {r[3]:7.3f} {r[4]:7.3f} {r[5]:7.3f} {r[6]:7.3f} {r[7]:6.2f}")
    print("AUC: SEDNet preset (density-EPE, 21 points, trapezoid, x100), per frame, valid = 0 < GT < 192 and "
          "finite disparity; NaN confidence ranked lowest; random = mean of 3 seeds")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.sednet_head", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train", help="train (resumes from the checkpoint)")
    t.add_argument("--minutes", type=float, default=5.0)
    t.add_argument("--lr", type=float, default=DEFAULT_LR)
    t.add_argument("--pixels", type=int, default=PIXELS_PER_ITER)
    t.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint")
    t.add_argument("--ckpt", type=Path, default=CKPT)
    t.add_argument("--shared", type=Path, default=None)
    e = sub.add_parser("export", help="export the checkpoint to ONNX + JSON sidecar")
    e.add_argument("--ckpt", type=Path, default=CKPT)
    e.add_argument("--out", type=Path, default=MODEL_OUT)
    for p in (t, e):
        p.add_argument(TRUST_FLAG, action="store_true", help="load --ckpt with torch.load(weights_only=False), "
                                                             "running its pickle: only a file you trust (recorded)")
    v = sub.add_parser("evaluate", help="AUC of the exported head on training and KITTI frames")
    v.add_argument("--model", type=Path, default=MODEL_OUT)
    v.add_argument("--shared", type=Path, default=None)
    a = ap.parse_args(argv)
    try:
        if a.cmd == "train":
            train(a.minutes, lr=a.lr, ckpt=a.ckpt, fresh=a.fresh, pixels=a.pixels, shared=a.shared,
                  trust=a.trust_checkpoint)
        elif a.cmd == "export":
            export(a.ckpt, a.out, trust=a.trust_checkpoint)
        else:
            evaluate(a.model, a.shared)
    except ConfbenchError as exc:
        print(f"sednet_head: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
