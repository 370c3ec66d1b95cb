"""A relative-depth prior *simulated from the ground-truth disparity* (no monocular network needed).

Meant for development and for running DDCV where no real monocular model is
available; results with it are labelled ``simulated`` everywhere (label,
``describe()["simulated"]`` and ``describe()["note"] = "relative depth
simulated from ground truth"``) and must never be reported as a real prior.

Construction from the GT disparity D (pixels, NaN invalid), for strength s:

1. holes in D (no GT) are filled with the nearest valid GT value (monocular
   networks predict everywhere);
2. D is normalised by its median, then distorted like a monocular network:
   a global monotone gamma ``x ** exp(0.25 s z)``, a smooth low-frequency
   multiplicative warp ``exp(0.35 s F)`` (F: unit-variance bicubic-upsampled
   random grid, about 4 x 6 cells), blurred depth edges (Gaussian, sigma =
   0.012 s x image diagonal) and lightly smoothed Gaussian noise (std
   0.03 s x the map's std);
3. a random positive affine map ``a x + b`` (a in [e^-1, e^1], b in
   [-1, 1]) is applied at every strength.

``strength=0`` therefore gives an exact increasing affine function of the GT
disparity on valid pixels; the distortions grow with s (1 = strong). All
random draws depend only on ``(seed, dataset, frame id)``, so the prior is
deterministic, and for a given frame the same draws are scaled by s (the
rank correlation with GT falls as s grows).
"""
from __future__ import annotations

import zlib
from typing import Optional

import numpy as np

from ..errors import ConfigError, MissingInputError
from .base import RELDEPTH, RelDepthProvider, resize_map

NOTE = "relative depth simulated from ground truth"


def fill_nearest(d: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Fill pixels outside ``valid`` with the value of the nearest valid pixel (Euclidean)."""
    from scipy import ndimage

    if valid.all():
        return d.copy()
    idx = ndimage.distance_transform_edt(~valid, return_distances=False, return_indices=True)
    return d[idx[0], idx[1]]


def smooth_field(rng: np.random.Generator, shape, cells=(4, 6)) -> np.ndarray:
    """A zero-mean, unit-std low-frequency random field: a random grid upsampled bicubically."""
    grid = rng.standard_normal((cells[0] + 1, cells[1] + 1)).astype(np.float32)
    f = resize_map(grid, shape, "bicubic")
    f = f - f.mean()
    sd = float(f.std())
    return f / sd if sd > 0 else f


def simulate_reldepth(gt: np.ndarray, strength: float = 0.5, seed: int = 0, key: str = "") -> np.ndarray:
    """The simulated prior for one GT disparity map (see the module docstring); float32, larger = closer."""
    import cv2

    gt = np.asarray(gt, dtype=np.float32)
    valid = np.isfinite(gt) & (gt > 0)
    if not valid.any():
        raise ValueError("the ground truth has no valid pixel")
    s = float(strength)
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(key.encode("utf-8"))])
    # draw every random quantity first, in a fixed order, so that all strengths share them
    z_gamma = float(rng.standard_normal())
    field = smooth_field(rng, gt.shape)
    noise = rng.standard_normal(gt.shape).astype(np.float32)
    a = float(np.exp(rng.uniform(-1.0, 1.0)))
    b = float(rng.uniform(-1.0, 1.0))

    x = fill_nearest(gt, valid).astype(np.float64)
    x = x / float(np.median(x[valid]))
    if s > 0:
        x = x ** np.exp(0.25 * s * z_gamma)
        x = x * np.exp(0.35 * s * field)
        sigma = 0.012 * s * float(np.hypot(*gt.shape))
        if sigma >= 0.3:
            x = cv2.GaussianBlur(x, (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REFLECT)
        n = cv2.GaussianBlur(noise, (0, 0), sigmaX=1.0, borderType=cv2.BORDER_REFLECT)
        n = n / max(float(n.std()), 1e-12)
        x = x + 0.03 * s * float(x.std()) * n
    return (a * x + b).astype(np.float32)


@RELDEPTH.register("simulated", description="a prior simulated from ground truth (development only; labelled)")
class SimulatedRelDepth(RelDepthProvider):
    kind = "simulated"
    simulated = True
    cacheable = False  # cheap, and depends on the GT rather than the image

    def __init__(self, strength: float = 0.5, seed: int = 0, name: Optional[str] = None):
        strength = float(strength)
        if not 0.0 <= strength <= 10.0:
            raise ConfigError(f"simulated relative depth: strength must be in [0, 10] (0 = exact, 1 = strong), got {strength}")
        self.strength, self.seed = strength, int(seed)
        label = f"simulated(strength={strength:g}" + (f", seed={self.seed}" if self.seed else "") + ")"
        self.name = name or label
        if "simulated" not in self.name:
            self.name = f"{self.name} [simulated]"

    def params(self) -> dict:
        return {"strength": self.strength, "seed": self.seed}

    def compute(self, frame, left_image, gt):
        if gt is None:
            raise MissingInputError(self.name, "ground truth", "a simulated relative depth is derived from GT, "
                                    f"which frame {frame.frame_id} does not have")
        try:
            return simulate_reldepth(gt, self.strength, self.seed, key=f"{frame.dataset}/{frame.frame_id}")
        except ValueError as exc:
            raise MissingInputError(self.name, "ground truth", f"frame {frame.frame_id}: {exc}") from None
