"""Built-in classic matchers (OpenCV SGBM and BM) as input disparity sources.

:func:`compute_matcher` is the one entry point (SEDNet head training imports
it); :class:`MatcherSource` wraps it as the ``"sgbm"`` / ``"bm"`` input kinds
with an on-disk cache.

Parameter rules (all overridable through ``params``; documented values are
what :func:`resolve_params` fills in):

* ``num_disparities``: the search range, a multiple of 16. From the frame's
  ``ndisp`` when known (rounded **up** to a multiple of 16), otherwise from
  the image width: ``ceil(width / 5 / 16) * 16`` (a KITTI-like rule: KITTI's
  1242-pixel-wide frames get 256, enough for their GT which stays below
  ~230 px). Capped so that it stays below the width, at least 16.
* ``min_disparity`` 0.
* SGBM: ``block_size`` 5, ``p1 = 8 * 3 * block_size**2``,
  ``p2 = 32 * 3 * block_size**2`` (OpenCV's recommended smoothness penalties
  for 3-channel images), ``uniqueness_ratio`` 10, ``speckle_window`` 100,
  ``speckle_range`` 2 px, ``disp12_max_diff`` 1, ``pre_filter_cap`` 63,
  ``mode`` ``"3way"`` (``cv2.STEREO_SGBM_MODE_SGBM_3WAY``, the fast
  three-direction-pass variant; ``"sgbm"`` = 5 directions, ``"hh"`` = the
  full 8-direction variant, ``"hh4"``). Colour images are matched as given.
* BM: grayscale (``cv2.COLOR_RGB2GRAY``), ``block_size`` 15,
  ``uniqueness_ratio`` 15, ``texture_threshold`` 10, ``pre_filter_cap`` 31,
  ``pre_filter_size`` 9, same speckle filter and ``disp12_max_diff``.
* ``speckle_range`` is in pixels for both (SGBM scales it by 16 internally;
  for BM it is multiplied by 16 here because BM compares the raw fixed-point
  values).

Output: OpenCV's fixed-point disparity (int16, 4 fractional bits) divided by
16 gives sub-pixel disparity in pixels. Pixels marked invalid by OpenCV
(``(min_disparity - 1) * 16``, including the left band of width
``num_disparities`` where the search range leaves the image, unmatched /
filtered pixels) and any disparity ``<= 0`` become NaN (confbench
disparities are positive).

Right-view disparity: the standard trick -- run the same matcher on the
horizontally flipped pair with the views swapped (flipped right as the
reference) and flip the result back.

Multi-scale stack (levels full, 1/2, 1/4, 1/8): both images are downscaled
with ``cv2.INTER_AREA`` to ``round(W / f) x round(H / f)``, the matcher runs
with the search range scaled by ``1/f`` (same rule: rounded up to 16), and
the result is upsampled to full size and multiplied by ``W / w_f`` so every
level is in full-resolution pixels. Upsampling is NaN-aware bilinear by
default (``upsample="bilinear"``: bilinear interpolation of the valid values
normalised by the bilinear weight of valid neighbours; a pixel is valid where
that weight is >= 0.5) or nearest-neighbour (``upsample="nearest"``, which
keeps the blocky validity pattern exactly). Level 0 is the full-resolution
map itself.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, Optional

import cv2
import numpy as np

from ..errors import ConfigError, InputError
from ..frame import Frame
from .base import INPUTS, InputMaps, InputSource

MATCHERS = ("sgbm", "bm")
STACK_FACTORS = (1, 2, 4, 8)

_SGBM_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}

_DEFAULTS: Dict[str, Dict[str, Any]] = {
    "sgbm": dict(num_disparities=None, min_disparity=0, block_size=5, p1=None, p2=None,
                 uniqueness_ratio=10, speckle_window=100, speckle_range=2, disp12_max_diff=1,
                 pre_filter_cap=63, mode="3way"),
    "bm": dict(num_disparities=None, min_disparity=0, block_size=15, uniqueness_ratio=15,
               texture_threshold=10, speckle_window=100, speckle_range=2, disp12_max_diff=1,
               pre_filter_cap=31, pre_filter_size=9),
}

#: width divisor of the search-range rule used when ``ndisp`` is unknown
WIDTH_DIVISOR = 5


def round_up16(x: float) -> int:
    """Smallest positive multiple of 16 that is >= ``x`` (at least 16)."""
    return max(16, int(math.ceil(float(x) / 16.0 - 1e-9)) * 16)


def _check_name(name: str) -> str:
    if name not in MATCHERS:
        from ..errors import UnknownNameError
        raise UnknownNameError("matcher", name, MATCHERS)
    return name


def resolve_params(name: str, width: int, ndisp: Optional[float] = None,
                   params: Optional[dict] = None) -> Dict[str, Any]:
    """The complete OpenCV parameter set for an image ``width`` pixels wide.

    ``ndisp`` is the search range in pixels at this resolution (None =
    unknown: use the width rule). ``params`` override the defaults; unknown
    keys raise :class:`ConfigError`.
    """
    _check_name(name)
    p = dict(_DEFAULTS[name])
    params = dict(params or {})
    unknown = sorted(set(params) - set(p))
    if unknown:
        raise ConfigError(f"matcher '{name}': unknown parameter(s) {unknown}; known: {sorted(p)}")
    p.update(params)
    bs = int(p["block_size"])
    if bs < 1 or bs % 2 == 0 or (name == "bm" and bs < 5):
        raise ConfigError(f"matcher '{name}': block_size must be odd and >= {5 if name == 'bm' else 1}, got {bs}")
    if name == "sgbm":
        if p["mode"] not in _SGBM_MODES:
            raise ConfigError(f"matcher 'sgbm': mode must be one of {sorted(_SGBM_MODES)}, got {p['mode']!r}")
        if p["p1"] is None:
            p["p1"] = 8 * 3 * bs * bs
        if p["p2"] is None:
            p["p2"] = 32 * 3 * bs * bs
    if p["num_disparities"] is None:
        nd = round_up16(ndisp) if ndisp is not None and ndisp > 0 else round_up16(width / WIDTH_DIVISOR)
        cap = max(16, ((int(width) - 1) // 16) * 16)
        p["num_disparities"] = int(min(nd, cap))
    elif int(p["num_disparities"]) % 16 or int(p["num_disparities"]) <= 0:
        raise ConfigError(f"matcher '{name}': num_disparities must be a positive multiple of 16, "
                          f"got {p['num_disparities']}")
    p["num_disparities"] = int(p["num_disparities"])
    return p


def _create(name: str, p: Dict[str, Any]):
    if name == "sgbm":
        return cv2.StereoSGBM_create(
            minDisparity=int(p["min_disparity"]), numDisparities=p["num_disparities"],
            blockSize=int(p["block_size"]), P1=int(p["p1"]), P2=int(p["p2"]),
            disp12MaxDiff=int(p["disp12_max_diff"]), preFilterCap=int(p["pre_filter_cap"]),
            uniquenessRatio=int(p["uniqueness_ratio"]), speckleWindowSize=int(p["speckle_window"]),
            speckleRange=int(p["speckle_range"]), mode=_SGBM_MODES[p["mode"]])
    m = cv2.StereoBM_create(numDisparities=p["num_disparities"], blockSize=int(p["block_size"]))
    m.setMinDisparity(int(p["min_disparity"]))
    m.setUniquenessRatio(int(p["uniqueness_ratio"]))
    m.setTextureThreshold(int(p["texture_threshold"]))
    m.setPreFilterCap(int(p["pre_filter_cap"]))
    m.setPreFilterSize(int(p["pre_filter_size"]))
    m.setSpeckleWindowSize(int(p["speckle_window"]))
    m.setSpeckleRange(int(p["speckle_range"]) * 16)  # BM compares raw 1/16-px values
    m.setDisp12MaxDiff(int(p["disp12_max_diff"]))
    return m


def _prepare(name: str, img: np.ndarray) -> np.ndarray:
    img = np.asarray(img)
    if img.dtype != np.uint8:
        raise InputError(f"matcher '{name}': images must be uint8, got {img.dtype}")
    if name == "bm":
        return img if img.ndim == 2 else cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(img)


def _run(name: str, left: np.ndarray, right: np.ndarray, p: Dict[str, Any]) -> np.ndarray:
    """One matcher pass on prepared images -> float32 disparity, NaN invalid.

    On images smaller than the block (coarse stack levels of small frames)
    the block size shrinks to the largest odd size that fits (P1/P2 keep
    their resolved values); below BM's minimum of 5 the result is all NaN.
    So is a search range at least as wide as the image.
    """
    h, w = left.shape[:2]
    if int(p["min_disparity"]) + int(p["num_disparities"]) >= w:
        # no pixel has its whole search range inside the image (and OpenCV's SGBM crashes here)
        return np.full((h, w), np.nan, np.float32)
    fit = min(h, w) if min(h, w) % 2 else min(h, w) - 1
    if int(p["block_size"]) > fit:
        if fit < (5 if name == "bm" else 1):
            return np.full((h, w), np.nan, np.float32)
        p = dict(p, block_size=fit)
    try:
        raw = _create(name, p).compute(left, right)
    except cv2.error as exc:
        raise InputError(f"matcher '{name}' failed on a {w}x{h} pair with {p}: {exc}") from None
    disp = raw.astype(np.float32) / np.float32(16.0)
    bad = (raw < int(p["min_disparity"]) * 16) | (disp <= 0)
    disp[bad] = np.nan
    return disp


def upsample_disparity(disp: np.ndarray, shape, mode: str = "bilinear") -> np.ndarray:
    """Resize a NaN-invalid map to ``shape`` = (H, W) WITHOUT rescaling its values.

    ``"nearest"``: ``cv2.INTER_NEAREST``. ``"bilinear"``: NaN-aware bilinear
    (valid values weighted by the bilinear weight of valid neighbours,
    NaN where that weight is below 0.5). float32 out.
    """
    H, W = int(shape[0]), int(shape[1])
    disp = np.asarray(disp, dtype=np.float32)
    if mode == "nearest":
        return cv2.resize(disp, (W, H), interpolation=cv2.INTER_NEAREST)
    if mode != "bilinear":
        raise ConfigError(f"upsample must be 'bilinear' or 'nearest', got {mode!r}")
    valid = np.isfinite(disp)
    num = cv2.resize(np.where(valid, disp, 0).astype(np.float32), (W, H), interpolation=cv2.INTER_LINEAR)
    den = cv2.resize(valid.astype(np.float32), (W, H), interpolation=cv2.INTER_LINEAR)
    out = np.full((H, W), np.nan, np.float32)
    ok = den >= 0.5
    out[ok] = num[ok] / den[ok]
    return out


def compute_matcher(name: str, left: np.ndarray, right: np.ndarray, ndisp: Optional[float] = None,
                    params: Optional[dict] = None, with_right: bool = True, with_stack: bool = True,
                    upsample: str = "bilinear") -> InputMaps:
    """Run OpenCV's SGBM (``name="sgbm"``) or BM (``"bm"``) on a rectified pair.

    ``left``, ``right``: uint8 (H, W, 3) RGB (or (H, W) grayscale) images.
    ``ndisp``: the search range in pixels when known (e.g. ``frame.ndisp``).
    ``params``: overrides of the defaults documented in this module.
    Returns :class:`InputMaps` with float32 (H, W) disparity (NaN invalid),
    the right-view disparity when ``with_right`` and the (4, H, W) stack of
    full, 1/2, 1/4, 1/8 resolution results in full-resolution pixels when
    ``with_stack`` (use :func:`resolve_params` to see the parameters used).
    """
    _check_name(name)
    left, right = np.asarray(left), np.asarray(right)
    if left.shape != right.shape:
        raise InputError(f"matcher '{name}': left image {left.shape} and right image {right.shape} differ in shape")
    if left.ndim not in (2, 3):
        raise InputError(f"matcher '{name}': images must be (H, W) or (H, W, 3), got {left.shape}")
    H, W = left.shape[:2]
    L, R = _prepare(name, left), _prepare(name, right)
    p0 = resolve_params(name, W, ndisp, params)
    disp = _run(name, L, R, p0)
    right_disp = None
    if with_right:
        right_disp = _run(name, np.ascontiguousarray(R[:, ::-1]), np.ascontiguousarray(L[:, ::-1]), p0)
        right_disp = np.ascontiguousarray(right_disp[:, ::-1])
    stack = None
    if with_stack:
        stack = np.empty((len(STACK_FACTORS), H, W), np.float32)
        stack[0] = disp
        for k, f in enumerate(STACK_FACTORS[1:], start=1):
            w, h = max(1, int(round(W / f))), max(1, int(round(H / f)))
            Ls = cv2.resize(L, (w, h), interpolation=cv2.INTER_AREA)
            Rs = cv2.resize(R, (w, h), interpolation=cv2.INTER_AREA)
            nd = None if ndisp is None else float(ndisp) / f
            user = dict(params or {})
            if user.get("num_disparities") is not None:  # an explicit range scales with the level
                nd = user.pop("num_disparities") / f
            pk = resolve_params(name, w, nd, user)
            small = _run(name, Ls, Rs, pk)
            stack[k] = upsample_disparity(small, (H, W), upsample) * np.float32(W / w)
    return InputMaps(disparity=disp, right_disparity=right_disp, stack=stack)


class MatcherSource(InputSource):
    """The ``"sgbm"`` / ``"bm"`` input kinds: compute per frame, cache on disk.

    Parameters are those of :func:`compute_matcher` (``params`` overrides
    and ``with_right``, ``with_stack``, ``upsample``). The search range comes
    from ``frame.ndisp`` when the dataset knows it. With a ``cache_dir``,
    results live in ``<cache_dir>/<name>/<dataset>/<frame_id>.pfm`` (+
    ``_right.pfm``, ``_s0..s3.pfm``) next to a key file; a changed parameter,
    OpenCV version or input image recomputes (see :mod:`.cache`).
    """

    def __init__(self, kind: str, name: Optional[str] = None, *, with_right: bool = True,
                 with_stack: bool = True, upsample: str = "bilinear", **params):
        self.kind = _check_name(kind)
        self.name = name or kind
        self.with_right, self.with_stack = bool(with_right), bool(with_stack)
        if upsample not in ("bilinear", "nearest"):
            raise ConfigError(f"input '{self.name}': upsample must be 'bilinear' or 'nearest', got {upsample!r}")
        self.upsample = upsample
        resolve_params(kind, 1024, None, params)  # validate now, not at the first frame
        self.params = dict(params)

    def cache_key(self, frame: Frame) -> dict:
        """Everything the result depends on (compared verbatim with the cached key)."""
        from ..identity import file_identity

        return {"kind": self.kind, "params": dict(sorted(self.params.items())), "ndisp": frame.ndisp,
                "with_right": self.with_right, "with_stack": self.with_stack,
                "upsample": self.upsample, "opencv": cv2.__version__,
                "left": file_identity(frame.left_path), "right": file_identity(frame.right_path)}

    def compute(self, frame: Frame) -> InputMaps:
        return compute_matcher(self.kind, frame.load_left(), frame.load_right(), ndisp=frame.ndisp,
                               params=self.params, with_right=self.with_right,
                               with_stack=self.with_stack, upsample=self.upsample)

    def provide(self, frame: Frame, cache_dir: Optional[Path] = None, needs=None) -> InputMaps:
        if cache_dir is None:
            return self.compute(frame)
        from .cache import load_cached, store_cached

        key = self.cache_key(frame)
        maps = load_cached(cache_dir, self.name, frame, key,
                           with_right=self.with_right, with_stack=self.with_stack)
        if maps is not None:
            return maps
        maps = self.compute(frame)
        store_cached(cache_dir, self.name, frame, key, maps)
        return maps

    def describe(self) -> dict:
        return {"name": self.name, "type": self.kind, "params": dict(self.params),
                "resolved_defaults": {k: v for k, v in _DEFAULTS[self.kind].items() if k not in self.params},
                "with_right": self.with_right, "with_stack": self.with_stack,
                "upsample": self.upsample, "opencv": cv2.__version__,
                "num_disparities_rule": f"frame ndisp rounded up to 16, else ceil(width/{WIDTH_DIVISOR}/16)*16"}


def _factory(kind):
    def make(name=None, **params):
        return MatcherSource(kind, name, **params)
    make.__doc__ = f"Build the '{kind}' input source (see MatcherSource)."
    return make


for _k in MATCHERS:
    INPUTS.register(_k, _factory(_k), description=f"OpenCV {_k.upper()} computed per frame")
