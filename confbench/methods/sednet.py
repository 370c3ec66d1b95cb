"""SEDNet in confbench: precomputed SEDNet uncertainty maps and the SEDNet uncertainty head.

Two methods are registered here:

``sednet`` (family "precomputed")
    Uncertainty maps that SEDNet (Chen et al., CVPR 2023, lly00412/SEDNet)
    wrote for each frame, loaded from files found by
    :class:`confbench.io.layout.FileLayout` with ``kind="uncertainty"``.
    ``kind`` declares what the files hold: ``"sigma"`` (σ, pixels, >= 0) or
    ``"log_sigma"`` (natural log of σ; what SEDNet's ``main.py --save_test``
    stores as ``uncert_est``; may be 0 or negative). Confidence = −σ or
    −log σ (the same ranking: log is monotonic). Raw float values are kept as
    they are (0 and negative values are valid); non-finite values become NaN
    (ranked least confident).

``sednet-head`` (family "learned-onnx")
    SEDNet's uncertainty decoder, a per-pixel MLP, run by onnxruntime on the
    multi-scale disparity stack ``inputs.stack`` (4, H, W): levels full, 1/2,
    1/4, 1/8 resolution, each upsampled and in full-resolution pixels.

Feature definition (checked against ``models/gwcnet.py::UncertaintyDecoder``
of lly00412/SEDNet): SEDNet's decoder receives the list of its four
predictions ``[pred0, pred1, pred2, pred3]`` where ``pred3`` is the final
(most refined) one, and uses its last output channel with ``pred3``. We map
that list to the stack as ``[stack[3], stack[2], stack[1], stack[0]]``
(coarsest first, finest/evaluated disparity last), so the last output channel
belongs to the full-resolution disparity. Each level is divided by
``maxdisp`` (192 by default, as in SEDNet) and the features are the squared
differences of all pairs ``(i, j), i < j`` of that list, in SEDNet's loop
order, i.e. in stack indices::

    (3,2) (3,1) (3,0) (2,1) (2,0) (1,0)

The MLP Linear(6,12)–ELU–Dropout(0.2)–Linear(12,6)–ELU–Dropout–Linear(6,4)
outputs log σ (natural log, σ in pixels) per list position; the last channel
is used and confidence = −log σ (higher = more confident).

Non-finite stack entries (``nan_policy``):

* where the full-resolution level ``stack[0]`` is not finite, confidence is
  NaN (no disparity, no confidence; ranked least confident);
* ``"fill"``: a non-finite coarser level is replaced by ``stack[0]`` at that
  pixel, so its pairs with the full-resolution level contribute 0;
* ``"lowest"`` (default, chosen on the training frames): any non-finite
  coarser level makes the pixel's confidence NaN (least confident).

The shipped weights (``confbench/models/sednet_head.onnx`` + ``.json``
sidecar; provenance in ``baselines/README_sednet.md``) were trained on the
OpenCV SGBM stacks of :func:`confbench.inputs.matchers.compute_matcher`; on
other stacks (BM, a network's scales) the head runs but is off its training
distribution.

The whole image is run in one onnxruntime call: the model is a 1×1
convolution graph over a (1, 6, H, W) float32 tensor named ``features``
with output ``log_sigma`` (1, 4, H, W), dynamic H and W.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Optional, Tuple

import numpy as np

from ..errors import ConfigError, FormatError, InputError, MissingInputError
from ..frame import Inputs
from .base import register_method

#: default ONNX model shipped with confbench and its JSON sidecar
MODEL_DIR = Path(__file__).resolve().parents[1] / "models"
DEFAULT_MODEL = MODEL_DIR / "sednet_head.onnx"

#: SEDNet's default maximum disparity (``--maxdisp 192``)
DEFAULT_MAXDISP = 192.0

#: the four stack levels in SEDNet's list order (coarsest first, evaluated disparity last)
SEDNET_ORDER = (3, 2, 1, 0)

#: feature pairs in stack indices, in SEDNet's ``index_combinations`` order
PAIRS: Tuple[Tuple[int, int], ...] = tuple(
    (SEDNET_ORDER[i], SEDNET_ORDER[j]) for i in range(4) for j in range(i + 1, 4))

NAN_POLICIES = ("fill", "lowest")
KINDS = ("sigma", "log_sigma")

ONNX_INPUT = "features"
ONNX_OUTPUT = "log_sigma"


# --------------------------------------------------------------------------- features

def check_stack(stack, shape: Optional[Tuple[int, int]] = None, method: str = "sednet-head") -> np.ndarray:
    """Return ``stack`` as float32 (4, H, W) or raise :class:`InputError` saying what is wrong."""
    s = np.asarray(stack)
    if s.ndim != 3 or s.shape[0] != 4:
        raise InputError(f"method '{method}': disparity stack has shape {s.shape}, expected (4, H, W) "
                         f"(full, 1/2, 1/4, 1/8 resolution levels in full-resolution pixels)")
    if shape is not None and tuple(s.shape[1:]) != tuple(shape):
        raise InputError(f"method '{method}': disparity stack is {s.shape[1:]} per level but the "
                         f"disparity is {tuple(shape)}; the stack must be at the frame's resolution")
    return s.astype(np.float32, copy=False)


def sednet_features(stack: np.ndarray, maxdisp: float = DEFAULT_MAXDISP,
                    nan_policy: str = "fill") -> Tuple[np.ndarray, np.ndarray]:
    """SEDNet head input features of a (4, H, W) disparity stack.

    Returns ``(features, invalid)``: ``features`` float32 (6, H, W), the
    squared differences ``((a - b) / maxdisp) ** 2`` for the stack-index pairs
    :data:`PAIRS` (dimensionless; disparities in pixels divided by
    ``maxdisp``); ``invalid`` bool (H, W), the pixels whose confidence must be
    NaN under ``nan_policy`` (see the module docstring). Features at invalid
    pixels are 0 (finite, so the network can run on the whole image).
    """
    if nan_policy not in NAN_POLICIES:
        raise ConfigError(f"sednet-head: nan_policy '{nan_policy}' unknown; expected one of {NAN_POLICIES}")
    if not maxdisp or not np.isfinite(maxdisp) or maxdisp <= 0:
        raise ConfigError(f"sednet-head: maxdisp must be a positive number of pixels, got {maxdisp!r}")
    s = check_stack(stack)
    finite = np.isfinite(s)
    ref = s[0]
    invalid = ~finite[0]
    if nan_policy == "lowest":
        invalid = invalid | ~finite[1:].all(axis=0)
    # fill every non-finite level with the full-resolution value (0 where that is missing too)
    ref0 = np.where(finite[0], ref, np.float32(0.0))
    levels = np.where(finite, s, ref0[None])
    a = levels[[p[0] for p in PAIRS]]
    b = levels[[p[1] for p in PAIRS]]
    # (a - b) / maxdisp == a / maxdisp - b / maxdisp, with less float32 cancellation
    feats = np.square((a - b) / np.float32(maxdisp)).astype(np.float32, copy=False)
    feats[:, invalid] = 0.0
    return np.ascontiguousarray(feats), invalid


# --------------------------------------------------------------------------- ONNX session

def _session(model: Path, threads: int):
    """The cached onnxruntime session for ``model`` (:func:`confbench.models.sessions.get_session`), checked
    for the head's input/output names."""
    from ..models.sessions import get_session

    model = Path(model)
    sess = get_session(model, threads, what="SEDNet head ONNX model (expected the file shipped in "
                                            "confbench/models/ or one exported by `python -m baselines.sednet_head export`)")
    names_in = [i.name for i in sess.get_inputs()]
    names_out = [o.name for o in sess.get_outputs()]
    if names_in != [ONNX_INPUT] or ONNX_OUTPUT not in names_out:
        raise FormatError(model, f"inputs {names_in} / outputs {names_out}; expected input "
                                 f"'{ONNX_INPUT}' (1,6,H,W) and output '{ONNX_OUTPUT}' (1,4,H,W)")
    return sess


def run_head(features: np.ndarray, model=DEFAULT_MODEL, threads: int = 1) -> np.ndarray:
    """Run the head on (6, H, W) features; returns log σ, float32 (4, H, W)."""
    sess = _session(Path(model), threads)
    x = np.ascontiguousarray(features[None], dtype=np.float32)
    out = sess.run([ONNX_OUTPUT], {ONNX_INPUT: x})[0]
    if out.ndim != 4 or out.shape[:2] != (1, 4) or out.shape[2:] != features.shape[1:]:
        raise FormatError(model, f"output '{ONNX_OUTPUT}' has shape {out.shape}, expected (1, 4, H, W)")
    return out[0].astype(np.float32, copy=False)


from ..checksum import sha256_file  # noqa: E402


def head_info(model=DEFAULT_MODEL) -> dict:
    """Provenance of the SEDNet head model: path, sha256 and its JSON sidecar's summary."""
    model = Path(DEFAULT_MODEL if model is None else model)
    if not model.is_file():
        raise FormatError(model, "SEDNet head ONNX model not found")
    info = {"model_path": str(model), "model_sha256": sha256_file(model)}
    side = model.with_suffix(".json")
    if side.is_file():
        try:
            meta = json.loads(side.read_text())
        except ValueError as exc:
            raise FormatError(side, f"sidecar is not valid JSON: {exc}") from None
        for k in ("provenance", "training_frames", "input_method", "iterations", "final_loss",
                  "deviations", "maxdisp"):
            if k in meta:
                info[f"model_{k}"] = meta[k]
        if meta.get("sha256") and meta["sha256"] != info["model_sha256"]:
            info["model_sha256_mismatch"] = f"sidecar says {meta['sha256']}"
    return info


# --------------------------------------------------------------------------- methods

@register_method(
    "sednet-head", family="learned-onnx", needs={"disparity", "stack"}, higher_is_better=True,
    description="SEDNet uncertainty head (per-pixel MLP on multi-scale disparity disagreement), "
                "confidence = -log sigma",
    provenance="architecture: Chen et al., CVPR 2023 (lly00412/SEDNet, UncertaintyDecoder); "
               "weights: trained by confbench on SGBM stacks (baselines/sednet_head.py)",
    info=head_info)
def sednet_head(inputs: Inputs, maxdisp: float = DEFAULT_MAXDISP, nan_policy: str = "lowest",
                model: Optional[str] = None, threads: int = 1) -> np.ndarray:
    """SEDNet uncertainty head on the disparity stack; float32 (H, W) confidence = −log σ (σ in px).

    ``maxdisp`` (pixels) normalises the disparities as in SEDNet; ``nan_policy``
    is "fill" or "lowest" (module docstring); ``model`` overrides the shipped
    ONNX file; ``threads`` = onnxruntime intra-op threads (0 = its default).
    """
    if inputs.stack is None:
        raise MissingInputError("sednet-head", "stack",
                                f"no multi-scale disparity stack for {inputs.dataset}/{inputs.frame_id} "
                                f"(input '{inputs.input_name}'); SEDNet's head needs the 4 scale "
                                f"predictions, e.g. an SGBM input computed with_stack=True")
    stack = check_stack(inputs.stack, inputs.shape)
    feats, invalid = sednet_features(stack, maxdisp=maxdisp, nan_policy=nan_policy)
    log_sigma = run_head(feats, DEFAULT_MODEL if model is None else model, threads)
    conf = -log_sigma[-1]
    conf[invalid] = np.nan
    return conf


def _read_raw_map(layout, path: Path) -> np.ndarray:
    """Read an uncertainty map keeping 0 / negative values (npy, npz, pfm, tiff; raw, unscaled).

    ``FileLayout.read`` with a non-disparity kind decodes via
    :func:`confbench.io.disparity.decode_raw` (``zero_invalid=False``), not
    ``read_disparity`` (which turns values <= 0 into NaN).
    """
    if layout.fmt == "auto" and Path(path).suffix.lower() == ".png":
        raise FormatError(path, "an uncertainty map as PNG is ambiguous (auto would read it as KITTI "
                                "uint16/256 with 0 = invalid): store float .npy/.pfm/.tiff, or pass "
                                "fmt='png' explicitly for raw integer values")
    return layout.read(path)


def _check_sednet(root=None, kind=None, fmt: str = "auto") -> None:
    if root is None:
        raise ConfigError("method 'sednet' needs parameter root= (folder of per-frame SEDNet uncertainty files)")
    if not Path(root).is_dir():
        raise ConfigError(f"method 'sednet': root {root} does not exist or is not a folder")
    if kind not in KINDS:
        raise ConfigError(f"method 'sednet' needs kind= one of {KINDS} (got {kind!r}); SEDNet's "
                          f"main.py --save_test stores log sigma (kind=log_sigma)")


def _sednet_layout(root, fmt: str = "auto", pattern: Optional[str] = None):
    from ..io.layout import FileLayout

    return FileLayout(root, kind="uncertainty", fmt=fmt, pattern=pattern)


def _sednet_files(frame, root=None, fmt: str = "auto", pattern: Optional[str] = None, **_):
    return {"uncertainty": _sednet_layout(root, fmt, pattern).find(frame)}


@register_method(
    "sednet", family="precomputed", needs={"disparity"}, higher_is_better=True,
    description="precomputed SEDNet uncertainty (sigma or log sigma files), confidence = -uncertainty",
    provenance="Chen et al., CVPR 2023, lly00412/SEDNet (uncertainty maps written by the user)",
    validate=_check_sednet, files=_sednet_files)
def sednet_precomputed(inputs: Inputs, root: Optional[str] = None, kind: Optional[str] = None,
                       fmt: str = "auto", pattern: Optional[str] = None) -> np.ndarray:
    """Precomputed SEDNet uncertainty; float32 (H, W) confidence = −σ (kind "sigma") or −log σ ("log_sigma").

    ``root`` is the folder of per-frame uncertainty files, ``kind`` must be
    declared (SEDNet's ``--save_test`` stores log σ), ``fmt`` / ``pattern``
    are passed to :class:`confbench.io.layout.FileLayout`.
    """
    _check_sednet(root, kind, fmt)
    layout = _sednet_layout(root, fmt, pattern)
    path = Path(layout.find(inputs.as_frame()))
    unc = np.asarray(_read_raw_map(layout, path), dtype=np.float32)
    return confidence_from_uncertainty(unc, kind, inputs.shape, path)


def confidence_from_uncertainty(unc: np.ndarray, kind: str, shape, path=None) -> np.ndarray:
    """−σ or −log σ as float32 (H, W); non-finite → NaN; checks shape and σ's sign."""
    if kind not in KINDS:
        raise ConfigError(f"SEDNet uncertainty kind '{kind}' unknown; expected one of {KINDS}")
    unc = np.asarray(unc, dtype=np.float32)
    if unc.ndim == 3 and 1 in (unc.shape[0], unc.shape[-1]):
        unc = unc.reshape(unc.shape[1:] if unc.shape[0] == 1 else unc.shape[:2])
    if unc.shape != tuple(shape):
        raise InputError(f"{path}: SEDNet uncertainty map has shape {unc.shape}, expected {tuple(shape)} "
                         f"(the frame's disparity resolution)")
    finite = np.isfinite(unc)
    if kind == "sigma" and finite.any() and np.nanmin(np.where(finite, unc, np.nan)) < 0:
        raise FormatError(path, "declared kind='sigma' but the map has negative values; sigma is >= 0 "
                                "(SEDNet's --save_test stores log sigma: use kind='log_sigma')")
    conf = np.where(finite, -unc, np.nan).astype(np.float32)
    return conf
