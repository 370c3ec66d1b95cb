"""The training schedules of ``confbench train``, as named presets with the papers' numbers.

A :class:`Schedule` says how many optimiser steps to take (``iterations``), how many samples per
step (``batch``: 9x9 patches for CCNN, 128x128 crops for LGC / OTB), the optimiser and its
learning rate, the step from which the learning rate is divided by 10 (``lr_drop_at``) and, for
LGC, the share of the iterations spent on its first stage (ConfNet; the rest trains the fusion net
with the local and global nets frozen, as the paper).

``official`` is what the paper states:

* CCNN (Poggi & Mattoccia, BMVC 2016): batch 64 patches of 9x9, SGD learning rate 0.003, 14 epochs,
  divided by 10 after epoch 10. The official checkpoint ``CCNN.model-595140`` sets the iteration
  count: 595,140 iterations (42,510 per epoch), the drop at 425,100 = 595,140 x 10 / 14;
* LGC-Net (Tosi et al., ECCV 2018): ConfNet and the fusion net 14 epochs each, SGD lr 0.003; the
  paper gives epochs, not steps, so the preset takes CCNN's 595,140 steps per stage (2 x 595,140,
  half for each stage), one 128x128 crop per step (16,384 fusion patches, more than CCNN's 64);
  derived, not stated: the sidecar says so;
* OTB (Poggi et al., ECCV 2020) has no fixed offline schedule in its paper (it adapts online on
  the target sequence): ``official`` is refused, one line; ``quick`` with ``--iterations N``.
* SEDNet's head (Chen et al., CVPR 2023) is trained jointly with GwcNet-gc end to end in the paper
  (Adam lr 1e-4): no schedule of the head alone, so ``official`` is refused; ``quick``: 200 Adam
  steps (lr 1e-3, as the shipped head) of 8,192 pixels of one frame each.

``quick``: a few hundred steps for trying the command (Adam, minutes on a CPU), never a
comparison. ``--iterations N`` stops a preset at N steps (its learning-rate step stays at the
preset's; a rerun with a larger N continues the same schedule).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Optional

from ..errors import ConfigError

#: the official CCNN checkpoint's iteration count (batch 64) and the paper's /10 step (epoch 10 of 14)
OFFICIAL_CCNN_ITERATIONS = 595140
OFFICIAL_CCNN_LR_DROP = 425100
MODELS = ("ccnn", "lgc", "otb", "sednet-head")


@dataclass(frozen=True)
class Schedule:
    """One training schedule (see the module docstring); ``paper`` says where its numbers come from."""

    name: str
    iterations: int
    batch: int
    optimizer: str            # "sgd" | "adam"
    lr: float
    lr_drop_at: Optional[int]
    paper: str
    #: LGC: share of the iterations for stage 1 (ConfNet); the rest trains the fusion net
    first_stage_share: float = 1.0

    def to_dict(self) -> dict:
        return asdict(self)

    def with_iterations(self, n: int) -> "Schedule":
        """The same schedule stopped at ``n`` steps (its learning-rate step stays where the preset puts
        it, so a later rerun with a larger ``n`` continues the same schedule)."""
        if n < 1:
            raise ConfigError(f"--iterations must be at least 1, got {n}")
        return replace(self, iterations=int(n), name=f"{self.name} (stopped at {n:,} iterations)")

    def same_as(self, other: dict) -> bool:
        """Whether a checkpoint's schedule (its :meth:`to_dict`) is this one, up to where it stops."""
        mine = {k: v for k, v in self.to_dict().items() if k not in ("iterations", "name")}
        return mine == {k: v for k, v in (other or {}).items() if k not in ("iterations", "name")}


_CCNN_PAPER = ("Poggi & Mattoccia BMVC 2016: KITTI 2012 frames 0-19 (AD-CENSUS input), batch 64 9x9 patches, "
               "SGD lr 0.003 divided by 10 after epoch 10 of 14 (the official checkpoint is at iteration 595,140)")
_LGC_PAPER = ("Tosi et al. ECCV 2018: KITTI 2012 frames 0-19; ConfNet 14 epochs, then the fusion net 14 epochs "
              "with the local and global nets frozen, SGD lr 0.003")
PRESETS = {
    ("ccnn", "official"): Schedule("official", OFFICIAL_CCNN_ITERATIONS, 64, "sgd", 0.003, OFFICIAL_CCNN_LR_DROP,
                                   _CCNN_PAPER),
    ("ccnn", "quick"): Schedule("quick", 300, 64, "adam", 1e-3, None, _CCNN_PAPER),
    ("lgc", "official"): Schedule("official", 2 * OFFICIAL_CCNN_ITERATIONS, 1, "sgd", 0.003, None, _LGC_PAPER, 0.5),
    ("lgc", "quick"): Schedule("quick", 60, 2, "adam", 1e-4, None, _LGC_PAPER, 0.65),
    ("sednet-head", "quick"): Schedule("quick", 200, 8192, "adam", 1e-3, None,
                                       "Chen et al. CVPR 2023: the head trained jointly with GwcNet-gc end to end "
                                       "(SceneFlow, then KITTI / VKITTI2), Adam lr 1e-4"),
    ("otb", "quick"): Schedule("quick", 60, 2, "adam", 1e-4, None,
                               "Poggi et al. ECCV 2020: self-supervised, adapted online on the target data"),
}
SCHEDULE_NAMES = ("quick", "official")


def get_schedule(model: str, name: str, iterations: Optional[int] = None) -> Schedule:
    """The preset ``name`` for ``model``, optionally stopped at ``iterations``; ConfigError (one line)
    for a preset the model's paper does not define."""
    if model not in MODELS:
        raise ConfigError(f"unknown model '{model}' to train; known: {', '.join(MODELS)}")
    key = (model, name)
    if key not in PRESETS:
        if name not in SCHEDULE_NAMES:
            raise ConfigError(f"unknown schedule '{name}'; known: {', '.join(SCHEDULE_NAMES)}")
        raise ConfigError(f"{model}: the paper states no fixed '{name}' schedule; use --schedule quick with "
                          f"--iterations N")
    s = PRESETS[key]
    return s if iterations is None or iterations == s.iterations else s.with_iterations(iterations)

