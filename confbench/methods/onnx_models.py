"""CNN confidence baselines run with onnxruntime: ``ccnn``, ``lgc``, ``otb`` and a generic ``onnx``.

The shipped networks live in ``confbench/models/<name>.onnx`` with a JSON
sidecar ``<name>.json`` (training frames, input disparity method, iterations,
sha256, conventions; see ``baselines/README.md``). Trained and exported by
``baselines/`` (PyTorch); the runtime needs only onnxruntime.

Conventions applied here, before the network sees the data:

* **invalid disparities** (NaN) are filled with 0, as the networks saw the
  holes of SGBM during training (and as the reference codes see 0 = invalid);
* **normalisation** (``normalisation`` param): ``"raw"`` feeds disparity in
  pixels (the shipped graphs normalise internally, e.g. CCNN divides by 255
  inside the graph), ``"div255"`` divides by 255 first, or a number multiplies
  the disparity. Default: the sidecar's ``normalisation``, else ``"raw"``. RGB
  images (LGC) are fed as float 0-255, channel order RGB, NCHW;
* **borders**: ``pad`` pixels of zeros are added on every side (CCNN: 4 = the
  radius of its 9x9 patch, its graph uses valid convolutions, so the output
  has the input's size and the border is not forced to 0); U-Nets (LGC, OTB)
  need H, W multiples of ``multiple`` = 16: the input is zero-padded at the
  bottom/right and the output cropped back;
* **tiling** (``tile`` param, pixels; default ``"auto"``: images above 1.5 MP run in
  1024-px tiles (LGC: above 0.5 MP in 672-px tiles, for < 1 GB at 1 MP; CCNN: above 384x384 px
  in 384-px tiles, for speed), smaller ones in one window; ``None`` never tiles): bounded memory;
  tiles overlap by ``overlap`` >= the receptive-field radius (default from the sidecar: 4 for
  CCNN, 80 for LGC/OTB whose measured receptive-field extent is 63 px) and
  window offsets are multiples of ``multiple``, so the tiled output equals the
  untiled one (up to float rounding; tested to 1e-5; CCNN's valid convolutions give the same
  floats per pixel, tested equal). The windows of one call reuse the session's memory arena,
  which is shrunk after the last one (``per_call_arena``, ``confbench/models/sessions.py``).

Output: float32 (H, W) confidence in [0, 1], higher = more likely correct
(|d - GT| <= 3 px for CCNN/LGC; the proxy target for OTB). Values at invalid
input pixels are computed like any other (from the 0 fill) and usually ignored
by the protocol.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import ConfbenchError, ConfigError, FormatError, InputError, MissingInputError
from ..frame import Inputs
from ..checksum import sha256_file
from ..models.sessions import get_session, release_options, resolve_providers  # noqa: F401  (re-exported)
from ..models.sidecar import default_model_path, read_sidecar
from .base import register_method


#: conventions used when a model has no sidecar JSON (per confbench method)
DEFAULT_SPECS = {
    "ccnn": dict(inputs=["disparity"], normalisation="raw", pad=4, multiple=1, radius=4,
                 # tiles of one call reuse the session's arena (confbench/models/sessions.py): with an
                 # overlap of only 2 x 4 px, tiling costs ~2 % more MACs and saves the page faults
                 # of all but the first tile (-10 % CPU on 375x1242, benchmarks/baselines_speed.py)
                 auto_tile_pixels=384 * 384, auto_tile=384),
    "lgc": dict(inputs=["disparity", "left_image"], normalisation="raw", pad=0, multiple=16, radius=80,
                # ~1.9 GB of activations per MP in one window: tile above 0.5 MP so that a 1 MP frame
                # peaks below 1 GB (benchmarks/baselines_speed.py --memory lgc --size 1000x1000)
                auto_tile_pixels=500_000, auto_tile=672),
    "otb": dict(inputs=["disparity"], normalisation="raw", pad=0, multiple=16, radius=80),
    "onnx": dict(inputs=["disparity"], normalisation="raw", pad=0, multiple=1, radius=0),
}

def _spec(method: str, model_path: Path, **over) -> dict:
    s = dict(DEFAULT_SPECS[method])
    side = read_sidecar(model_path)
    for k in ("inputs", "normalisation", "pad", "multiple", "radius"):
        if k in side:
            s[k] = side[k]
    for k, v in over.items():
        if v is not None:
            s[k] = v
    return s


def _normalise_disp(d: np.ndarray, normalisation) -> np.ndarray:
    d = np.nan_to_num(np.asarray(d, np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    if normalisation in (None, "raw"):
        return d
    if normalisation == "div255":
        return d / np.float32(255.0)
    if isinstance(normalisation, (int, float)) and not isinstance(normalisation, bool):
        return d * np.float32(normalisation)
    raise ConfigError(f"normalisation must be 'raw', 'div255' or a number, got {normalisation!r}")


def _prepare(inputs: Inputs, spec: dict, method: str) -> np.ndarray:
    """Stack the model's input planes as float32 (C, H, W)."""
    planes = []
    for name in spec["inputs"]:
        if name in ("disparity", "right_disparity"):
            a = getattr(inputs, name)
            if a is None:
                raise MissingInputError(method, name)
            planes.append(_normalise_disp(a, spec["normalisation"])[None])
        elif name in ("left_image", "right_image"):
            im = getattr(inputs, name)
            if im is None:
                raise MissingInputError(method, name)
            im = np.asarray(im)
            if im.ndim == 2:
                im = np.repeat(im[:, :, None], 3, axis=2)
            if im.shape[:2] != inputs.shape:
                raise InputError(f"method '{method}': {name} shape {im.shape[:2]} differs from the "
                                 f"disparity shape {inputs.shape}")
            planes.append(im.astype(np.float32).transpose(2, 0, 1))
        elif name == "reldepth":
            if inputs.reldepth is None:
                raise MissingInputError(method, name)
            planes.append(np.nan_to_num(inputs.reldepth.astype(np.float32))[None])
        else:
            raise ConfigError(f"method '{method}': unknown model input '{name}'; known "
                              "disparity, right_disparity, left_image, right_image, reldepth")
    return np.concatenate(planes, 0)


def _split_planes(x: np.ndarray, spec: dict, sess) -> dict:
    """Feed dict: one graph input per confbench input (images have 3 planes)."""
    names = [i.name for i in sess.get_inputs()]
    sizes = [3 if n in ("left_image", "right_image") else 1 for n in spec["inputs"]]
    if len(names) == 1 and len(sizes) > 1:  # one stacked input
        return {names[0]: x[None]}
    if len(names) != len(sizes):
        raise ConfigError(f"ONNX model takes {len(names)} inputs {names}, but inputs={spec['inputs']} "
                          f"lists {len(sizes)}")
    feed, c = {}, 0
    for n, s in zip(names, sizes):
        feed[n] = np.ascontiguousarray(x[None, c:c + s])
        c += s
    return feed


def _run_window(sess, x: np.ndarray, spec: dict, run_options=None) -> np.ndarray:
    """Run on one (C, h, w) window: zero-pad by ``pad``, crop the output to (h, w)."""
    p = int(spec["pad"])
    xp = np.pad(x, ((0, 0), (p, p), (p, p))) if p else x
    feed = _split_planes(xp, spec, sess)
    out = (sess.run(None, feed, run_options) if run_options is not None else sess.run(None, feed))[0]
    out = np.asarray(out, np.float32).reshape(out.shape[-2:])
    h, w = x.shape[1:]
    if out.shape == (h, w):
        return out
    if out.shape == xp.shape[1:]:
        return out[p:p + h, p:p + w]
    raise InputError(f"ONNX model returned a {out.shape} map for a {xp.shape[1:]} input "
                     f"(expected {(h, w)} or {xp.shape[1:]}); check its pad convention")


#: ``tile="auto"`` (the default) tiles images above this many pixels into AUTO_TILE-pixel tiles
AUTO_TILE_PIXELS = 1_500_000
AUTO_TILE = 1024


def windows(hw, spec: dict, tile=None, overlap: Optional[int] = None):
    """The windows run_model runs for an (H, W) frame: ``[]`` for one untiled window, else a list of
    ((y0, y1, x0, x1) the core a window fills, (wy0, wy1, wx0, wx1) the window) in pixels of the
    frame padded to the spec's multiple. ``tile="auto"``: the spec's ``auto_tile`` above its
    ``auto_tile_pixels`` (default AUTO_TILE above AUTO_TILE_PIXELS)."""
    m = max(1, int(spec["multiple"]))
    Hm, Wm = (-(-v // m) * m for v in hw)
    if tile == "auto":  # bounded memory on large images (CCNN: also speed, see DEFAULT_SPECS)
        limit, size = spec.get("auto_tile_pixels", AUTO_TILE_PIXELS), spec.get("auto_tile", AUTO_TILE)
        tile = size if Hm * Wm > limit else None
    if not tile or (tile >= Hm and tile >= Wm):
        return []
    R = int(spec["radius"] if overlap is None else overlap)
    R = -(-R // m) * m
    T = max(m, (int(tile) // m) * m)
    core = T - 2 * R
    if core < m:
        raise ConfigError(f"tile {tile} too small for overlap {R} (multiple {m}): need tile >= {2 * R + m}")
    out = []
    for y0 in range(0, Hm, core):  # loop over tiles, not pixels
        y1 = min(Hm, y0 + core)
        for x0 in range(0, Wm, core):
            x1 = min(Wm, x0 + core)
            out.append(((y0, y1, x0, x1), (max(0, y0 - R), min(Hm, y1 + R), max(0, x0 - R), min(Wm, x1 + R))))
    return out


def run_model(sess, x: np.ndarray, spec: dict, tile=None, overlap: Optional[int] = None, release=None):
    """Run a model over the (C, H, W) input, optionally in tiles (:func:`windows`); returns
    float32 (H, W).

    ``release``: onnxruntime ``RunOptions`` given to the last window's run only (the methods pass
    :func:`confbench.models.sessions.release_options` for tiled calls: the tiles reuse the
    session's arena, which is shrunk when the call's last window has run)."""
    C, H, W = x.shape
    m = max(1, int(spec["multiple"]))
    Hm, Wm = -(-H // m) * m, -(-W // m) * m
    if (Hm, Wm) != (H, W):
        x = np.pad(x, ((0, 0), (0, Hm - H), (0, Wm - W)))
    wins = windows((H, W), spec, tile, overlap)
    if not wins:
        return _run_window(sess, x, spec, release)[:H, :W]
    out = np.empty((Hm, Wm), np.float32)
    for k, ((y0, y1, x0, x1), (wy0, wy1, wx0, wx1)) in enumerate(wins):
        o = _run_window(sess, x[:, wy0:wy1, wx0:wx1], spec, release if k == len(wins) - 1 else None)
        out[y0:y1, x0:x1] = o[y0 - wy0:y1 - wy0, x0 - wx0:x1 - wx0]
    return out[:H, :W]


def run_file(path, x: np.ndarray, spec: dict, threads=0, providers=None, tile="auto",
             overlap: Optional[int] = None) -> np.ndarray:
    """:func:`run_model` of the model file ``path`` through the session factory: a tiled call
    runs on the ``per_call_arena`` session (its windows share one arena, shrunk after the last),
    a one-window call on the arena-less one (one run has nothing to reuse, and onnxruntime's
    arena rounds its memory up)."""
    tiled = bool(windows(x.shape[1:], spec, tile, overlap))
    sess = get_session(path, threads, providers, per_call_arena=tiled)
    return run_model(sess, x, spec, tile=tile, overlap=overlap, release=release_options() if tiled else None)


def model_info(method: str, model=None) -> dict:
    """Model path, sha256 and the provenance sidecar, for run.json."""
    path = Path(model) if model else default_model_path(method)
    d = {"model_path": str(path)}
    if path.is_file():
        d["model_sha256"] = sha256_file(path)
        side = read_sidecar(path)
        if side:
            d["model_provenance"] = side
            if side.get("sha256") and side["sha256"] != d["model_sha256"]:
                d["model_sha256_mismatch"] = f"sidecar says {side['sha256']}"
    else:
        d["model_missing"] = True
    return d


def _make(method: str):
    def run(inputs: Inputs, model=None, threads: int = 0, providers=None, tile="auto",
            overlap: Optional[int] = None, normalisation=None, pad: Optional[int] = None,
            multiple: Optional[int] = None, input_names=None):
        path = Path(model) if model else default_model_path(method)
        if not path.is_file():
            raise FormatError(path, f"ONNX model for '{method}' not found (train/export with baselines/, "
                                    "or pass model=<your .onnx>)")
        spec = _spec(method, path, normalisation=normalisation, pad=pad, multiple=multiple,
                     inputs=list(input_names) if input_names else None)
        return run_file(path, _prepare(inputs, spec, method), spec, threads, providers, tile, overlap)

    def info(**params):
        d = model_info(method, params.get("model"))
        try:
            d["execution_providers"] = resolve_providers(params.get("providers"))
        except ConfbenchError as exc:
            d["execution_providers_error"] = str(exc)
        d["threads"] = int(params.get("threads") or 0) or "onnxruntime default (all cores)"
        return d

    run.__name__ = f"{method}_onnx"
    return run, info


_DOCS = {
    "ccnn": "CCNN (Poggi & Mattoccia 2016): 9x9-patch CNN on the disparity, via onnxruntime",
    "lgc": "LGC-Net (Tosi et al. 2018): local CCNN + global ConfNet (RGB + disparity) + fusion, via onnxruntime",
    "otb": "OTB (Poggi et al. 2020): self-supervised U-Net on the disparity, via onnxruntime",
    "onnx": "a user's own ONNX confidence network (params model=, input_names=, normalisation=, pad=, multiple=)",
}
_NEEDS = {"ccnn": {"disparity"}, "lgc": {"disparity", "left_image"}, "otb": {"disparity"},
          "onnx": {"disparity"}}

for _name in ("ccnn", "lgc", "otb", "onnx"):
    _f, _i = _make(_name)
    register_method(_name, family="learned-onnx", needs=_NEEDS[_name], higher_is_better=True,
                    description=_DOCS[_name], provenance="baselines/README.md", info=_i)(_f)

# int8 variants written by baselines/quantize.py (static QDQ); same conventions as the fp32 model
for _name in ("ccnn", "lgc", "otb"):
    DEFAULT_SPECS[_name + "-int8"] = DEFAULT_SPECS[_name]
    _f, _i = _make(_name + "-int8")
    register_method(_name + "-int8", family="learned-onnx", needs=_NEEDS[_name], higher_is_better=True, auto=False,
                    description=_DOCS[_name] + ", int8-quantised (baselines/quantize.py)",
                    provenance="baselines/README.md (quantised variants)", info=_i)(_f)

