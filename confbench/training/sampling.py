"""Random training samples for the learned baselines (numpy only; the loop makes tensors of them).

Every frame passed in has ``disp`` (float32 (H, W) input disparity, pixels, NaN = invalid), ``gt``
(same, the ground truth) and ``left`` (uint8 (H, W, 3) RGB).

* :class:`Patches` (CCNN): 9x9 disparity patches (NaN filled with 0, the frame zero-padded by 4)
  centred on pixels where both GT and the input are valid, label |d - GT| <= 3 px;
* :class:`Crops` (LGC, OTB): aligned crops (default 128x128) of disparity, RGB (0-255, CHW),
  target and weight maps; half of them flipped vertically (keeps the stereo geometry). Frames are
  drawn in proportion to their weighted pixels.

The random state is a ``numpy.random.Generator`` the caller owns (the loop saves and restores its
state with each checkpoint, so a resumed training draws what an uninterrupted one would).
"""
from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .labels import correctness_labels

CROP = 128


class Patches:
    """Random 9x9 disparity patches with their centre labels (see the module docstring)."""

    def __init__(self, frames, rng: np.random.Generator):
        self.views, coords, labels = [], [], []
        for i, f in enumerate(frames):
            lab, w = correctness_labels(f.disp, f.gt)
            pad = np.pad(np.nan_to_num(f.disp, nan=0.0).astype(np.float32), 4)
            self.views.append(np.lib.stride_tricks.sliding_window_view(pad, (9, 9)))
            ys, xs = np.nonzero(w > 0)
            coords.append(np.stack([np.full_like(ys, i), ys, xs], 1))
            labels.append(lab[ys, xs])
        self.coords = np.concatenate(coords)
        if not len(self.coords):
            raise ConfigError("no training pixel: no frame has a pixel where both GT and the input disparity are valid")
        self.labels = np.concatenate(labels).astype(np.float32)
        self.rng = rng

    def batch(self, n: int):
        """``(x (n, 1, 9, 9) float32 px, y (n, 1, 1, 1) float32 0/1)``."""
        idx = self.rng.integers(0, len(self.coords), n)
        c = self.coords[idx]
        x = np.empty((n, 1, 9, 9), np.float32)
        for i in np.unique(c[:, 0]):  # loop over frames, not pixels
            m = c[:, 0] == i
            x[m, 0] = self.views[i][c[m, 1], c[m, 2]]
        return x, self.labels[idx].reshape(n, 1, 1, 1)


class Crops:
    """Random aligned crops of (disparity px filled 0, RGB 0-255, target, weight) over frames."""

    def __init__(self, frames, targets, rng: np.random.Generator, size: int = CROP):
        self.items = []
        for f, (tg, w) in zip(frames, targets):
            if min(f.disp.shape) < size:
                raise ConfigError(f"frame {f.name} is {f.disp.shape[0]}x{f.disp.shape[1]} px, smaller than the "
                                  f"{size}x{size} training crop; train on larger frames")
            self.items.append((np.nan_to_num(f.disp, nan=0.0).astype(np.float32),
                               f.left.transpose(2, 0, 1).astype(np.float32), tg, w))
        sizes = np.array([w.sum() for *_, w in self.items], float)
        if not sizes.sum():
            raise ConfigError("no training pixel: every target weight is 0 on the training frames")
        self.p = sizes / sizes.sum()
        self.rng, self.size = rng, size

    def batch(self, n: int):
        """``[disp (n,1,s,s), rgb (n,3,s,s), target (n,1,s,s), weight (n,1,s,s)]`` float32."""
        out = [[], [], [], []]
        s = self.size
        for _ in range(n):
            d, rgb, tg, w = self.items[self.rng.choice(len(self.items), p=self.p)]
            y = self.rng.integers(0, d.shape[0] - s + 1)
            x = self.rng.integers(0, d.shape[1] - s + 1)
            if self.rng.random() < 0.5:  # vertical flip keeps the stereo geometry
                sl = (slice(y + s - 1, None if y == 0 else y - 1, -1), slice(x, x + s))
            else:
                sl = (slice(y, y + s), slice(x, x + s))
            out[0].append(d[sl][None])
            out[1].append(rgb[(slice(None),) + sl])
            out[2].append(tg[sl][None])
            out[3].append(w[sl][None])
        return [np.ascontiguousarray(np.stack(o)) for o in out]
