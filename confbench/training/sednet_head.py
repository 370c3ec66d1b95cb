"""SEDNet's uncertainty head for ``confbench train sednet-head``: torch model, SEDNet's loss, pixel sampler, ONNX.

Architecture and loss follow lly00412/SEDNet (``models/gwcnet.py`` ``UncertaintyDecoder`` and
``models/loss.py`` ``UC_loss``; read, not copied):

* features: :func:`confbench.methods.sednet.sednet_features` (the runtime's own function): the six
  squared pairwise differences of the four stack levels, each divided by ``maxdisp`` = 192 px;
  SEDNet's list order is coarsest first, the full-resolution (evaluated) disparity last;
* MLP Linear(6,12)-ELU-Dropout(0.2)-Linear(12,6)-ELU-Dropout(0.2)-Linear(6,4) giving log sigma for
  each list position (sigma in pixels);
* loss per position k (weights 0.5, 0.5, 0.7, 1.0 as SEDNet): Laplace NLL |d_k - GT| / sigma_k +
  log sigma_k on the inliers (|EPE - mean(EPE)| < 3 std(EPE)) plus KL(p_EPE || p_sigma) between
  soft histograms over 11 bins centred at mean(EPE) + b std(EPE), b = logspace(0, log10 6, 11) - 1.

Training preconditions the first layer (features x ``FEATURE_SCALE`` = maxdisp), folded into
fc1's weights at export (:func:`fold_feature_scale`), so the ONNX graph takes SEDNet's features.
:class:`Pixels`: each batch is ``PIXELS_PER_ITER`` random valid pixels of one random frame
(SEDNet's histograms and inlier statistics are per batch); valid = 0 < GT < maxdisp and a finite
full-resolution disparity. Used by ``baselines/sednet_head.py`` too (one implementation).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, Tuple

import numpy as np

MAXDISP = 192.0
SCALE_WEIGHTS = (0.5, 0.5, 0.7, 1.0)
N_BINS = 11
INLIER_STD = 3.0
PIXELS_PER_ITER = 8192
#: training-time preconditioning of the first layer (folded into the exported weights)
FEATURE_SCALE = MAXDISP


def _torch():
    import torch

    return torch


def build_model():
    """SEDNet's UncertaintyDecoder as a torch module mapping (N, 6) features to (N, 4) log σ."""
    torch = _torch()
    nn = torch.nn

    class UncertaintyHead(nn.Module):
        def __init__(self):
            super().__init__()
            self.fc1 = nn.Linear(6, 12)
            self.fc2 = nn.Linear(12, 6)
            self.fc3 = nn.Linear(6, 4)
            self.act = nn.ELU()
            self.dropout = nn.Dropout(p=0.2)

        def forward(self, x):
            x = self.dropout(self.act(self.fc1(x)))
            x = self.dropout(self.act(self.fc2(x)))
            return self.fc3(x)

    return UncertaintyHead()


def soft_histograms(epe, sigma, bins):
    """SEDNet's soft assignment: (p_EPE, p_σ), each (n_bins,), summing to 1.

    Bin centres are mean(EPE) + bins · std(EPE) (unbiased std, as torch.std);
    each value's assignment is softmax over bins of 10 · exp(−(c − x)² / 5).
    """
    torch = _torch()
    c = epe.mean() + bins * epe.std()
    pe = torch.softmax(10 * torch.exp(-(c[None, :] - epe[:, None]) ** 2 / 5), dim=1).mean(0)
    ps = torch.softmax(10 * torch.exp(-(c[None, :] - sigma[:, None]) ** 2 / 5), dim=1).mean(0)
    return pe, ps


def log_bins():
    torch = _torch()
    return torch.logspace(0, math.log10(6), N_BINS) - 1


def sednet_loss(log_sigma, disps, gt, bins=None) -> Tuple[object, Dict[str, float]]:
    """SEDNet's UC loss on N pixels.

    ``log_sigma`` (N, 4), ``disps`` (N, 4) the disparity of each list position
    (SEDNet order: coarsest first, full resolution last), ``gt`` (N,), pixels.
    Returns ``(loss tensor, stats)``.
    """
    torch = _torch()
    if bins is None:
        bins = log_bins()
    total = 0.0
    stats = {}
    for k, w in enumerate(SCALE_WEIGHTS):
        epe = (disps[:, k] - gt).abs()
        ls = log_sigma[:, k]
        sigma = torch.exp(ls)
        nll = epe / sigma + ls
        pe, ps = soft_histograms(epe, sigma, bins)
        kl = torch.sum(pe * (torch.log(pe) - torch.log(ps)))
        inl = (epe - epe.mean()).abs() < INLIER_STD * epe.std()
        if inl.any():
            term = nll[inl].mean() + kl
        else:
            term = nll.mean() + kl
        total = total + w * term
        stats[f"kl{k}"] = float(kl.detach())
    stats["loss"] = float(total.detach())
    return total, stats


def fold_feature_scale(state_dict: dict, feature_scale: float) -> dict:
    """State dict of the same function on unscaled features: fc1.weight * feature_scale."""
    sd = {k: v.detach().clone() if hasattr(v, "detach") else v for k, v in state_dict.items()}
    sd["fc1.weight"] = sd["fc1.weight"] * float(feature_scale)
    return sd


def onnx_from_state(state_dict: dict, path: Path, opset: int = 17) -> None:
    """Write the head as a 1×1-convolution ONNX graph: ``features`` (1,6,H,W) → ``log_sigma`` (1,4,H,W)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    def arr(name):
        v = state_dict[name]
        return v.detach().cpu().numpy().astype(np.float32) if hasattr(v, "detach") else np.asarray(v, np.float32)

    inits, nodes = [], []
    x = "features"
    for i, (fc, act) in enumerate((("fc1", True), ("fc2", True), ("fc3", False))):
        w = arr(f"{fc}.weight")
        b = arr(f"{fc}.bias")
        inits.append(numpy_helper.from_array(w.reshape(w.shape[0], w.shape[1], 1, 1), f"{fc}_w"))
        inits.append(numpy_helper.from_array(b, f"{fc}_b"))
        y = "log_sigma" if fc == "fc3" else f"{fc}_out"
        nodes.append(helper.make_node("Conv", [x, f"{fc}_w", f"{fc}_b"], [y], kernel_shape=[1, 1],
                                      name=f"{fc}_conv1x1"))
        x = y
        if act:
            nodes.append(helper.make_node("Elu", [x], [f"{fc}_elu"], alpha=1.0, name=f"{fc}_elu"))
            x = f"{fc}_elu"
    graph = helper.make_graph(
        nodes, "sednet_uncertainty_head",
        [helper.make_tensor_value_info("features", TensorProto.FLOAT, [1, 6, "H", "W"])],
        [helper.make_tensor_value_info("log_sigma", TensorProto.FLOAT, [1, 4, "H", "W"])],
        initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)],
                              producer_name="confbench training/sednet_head.py")
    model.ir_version = 8
    model.doc_string = ("SEDNet uncertainty head (Chen et al., CVPR 2023) trained by confbench on SGBM "
                        "stacks; input: 6 squared pairwise differences of the 4 stack levels / maxdisp; "
                        "output: log sigma (pixels) per level, SEDNet order (last = full resolution)")
    onnx.checker.check_model(model)
    path.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(path))


class Pixels:
    """Random valid pixels of one random frame per batch: ``(features x FEATURE_SCALE (n, 6),
    level disparities (n, 4) in SEDNet order, GT (n,))`` float32. Frames need ``stack`` (4, H, W)."""

    def __init__(self, frames, rng: np.random.Generator, maxdisp: float = MAXDISP,
                 feature_scale: float = FEATURE_SCALE):
        from ..errors import ConfigError
        from ..methods.sednet import SEDNET_ORDER, sednet_features

        self.items = []
        for f in frames:
            if getattr(f, "stack", None) is None:
                raise ConfigError(f"{f.name}: the input gives no multi-scale stack; sednet-head trains on the 4 "
                                  f"levels (a built-in matcher such as --input sgbm gives them)")
            feats, invalid = sednet_features(f.stack, maxdisp=maxdisp, nan_policy="fill")
            ref = np.where(np.isfinite(f.stack[0]), f.stack[0], 0)
            levels = np.where(np.isfinite(f.stack), f.stack, ref[None])[list(SEDNET_ORDER)]
            valid = ~invalid & np.isfinite(f.gt) & (f.gt > 0) & (f.gt < maxdisp)
            if valid.any():
                self.items.append(((feats[:, valid].T * np.float32(feature_scale)).astype(np.float32),
                                   levels[:, valid].T.astype(np.float32), f.gt[valid].astype(np.float32)))
        if not self.items:
            raise ConfigError(f"no training pixel: no frame has 0 < GT < {maxdisp:g} px with a finite disparity")
        self.rng = rng

    def batch(self, n: int):
        f, d, g = self.items[int(self.rng.integers(len(self.items)))]
        if len(g) > n:
            idx = self.rng.integers(0, len(g), n)
            f, d, g = f[idx], d[idx], g[idx]
        return np.ascontiguousarray(f), np.ascontiguousarray(d), np.ascontiguousarray(g)


def sednet_step(model, opt, src, n: int, bins) -> float:
    """One Adam step of SEDNet's loss on a batch of ``n`` pixels; a non-finite loss is skipped
    (no update) and returned as NaN."""
    torch = _torch()
    f, d, g = (torch.from_numpy(a) for a in src.batch(n))
    loss, st = sednet_loss(model(f), d, g, bins)
    opt.zero_grad()
    if not math.isfinite(st["loss"]):
        return float("nan")
    loss.backward()
    opt.step()
    return st["loss"]
