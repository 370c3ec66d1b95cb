"""The training loop of the learned baselines (torch): one optimiser step, and a resumable run.

:func:`step` is one optimiser step of a model on a batch (CCNN: sigmoid cross-entropy on 9x9
patches; OTB: masked sigmoid cross-entropy on crops of the proxy targets; LGC stage ``confnet``:
ConfNet on crops, stage ``fusion``: the fusion net with the local CCNN and ConfNet frozen).

:func:`run_training` runs a :class:`~confbench.training.schedules.Schedule` to its iteration count
(or ``minutes`` of accumulated training time, whichever first) and writes the checkpoint
``{"state", "opts", "train", "meta"}`` (plain types and tensors: read back without trust by
:func:`confbench.io.checkpoint.load_checkpoint`) every ``save_every`` seconds, at the end and on
SIGINT / SIGTERM; a rerun with the same checkpoint continues from its iteration with the optimiser
state and both random states (the sampler's numpy generator, torch's for dropout) as they were, so
an interrupted and resumed training gives the same weights as an uninterrupted one.
"""
from __future__ import annotations

import signal
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import numpy as np

from ..atomic import atomic_write_with
from ..errors import ConfigError
from ..io.checkpoint import load_checkpoint
from .labels import correctness_labels, otb_proxy_targets
from .sampling import Crops, Patches
from .schedules import Schedule


def _torch():
    import torch

    return torch


def build_model(kind: str):
    """A fresh torch model: ``ccnn``, ``lgc``, ``otb`` (:mod:`confbench.training.models`) or
    ``sednet-head`` (:mod:`confbench.training.sednet_head`)."""
    from .models import CCNN, LGC, OTB

    if kind == "sednet-head":
        from .sednet_head import build_model as head

        return head()
    return {"ccnn": CCNN, "lgc": LGC, "otb": OTB}[kind]()


def optimizers(kind: str, model, schedule: Schedule) -> dict:
    """The schedule's optimiser(s): one for CCNN / OTB, one per LGC stage (ConfNet, fusion)."""
    torch = _torch()
    make = {"sgd": torch.optim.SGD, "adam": torch.optim.Adam}[schedule.optimizer]
    if kind == "lgc":
        return {"confnet": make(model.glob.parameters(), lr=schedule.lr),
                "fusion": make(model.fusion.parameters(), lr=schedule.lr)}
    return {"main": make(model.parameters(), lr=schedule.lr)}


def sampler(kind: str, frames, rng: np.random.Generator):
    """The batch source of ``kind`` over the frames (:mod:`confbench.training.sampling`)."""
    if kind == "sednet-head":
        from .sednet_head import Pixels

        return Pixels(frames, rng)
    if kind == "ccnn":
        return Patches(frames, rng)
    if kind == "lgc":
        return Crops(frames, [correctness_labels(f.disp, f.gt) for f in frames], rng)
    return Crops(frames, [otb_proxy_targets(f.left, f.right, f.disp) for f in frames], rng)


def _masked_bce(logit, target, weight):
    F = _torch().nn.functional
    loss = F.binary_cross_entropy_with_logits(logit, target, reduction="none")
    return (loss * weight).sum() / weight.sum().clamp_min(1.0)


def step(kind: str, model, opts: dict, src, batch: int, stage: str) -> float:
    """One optimiser step on a fresh batch; returns the batch loss (sednet-head: NaN for a skipped,
    non-finite batch)."""
    torch = _torch()
    F = torch.nn.functional
    t = lambda a: torch.from_numpy(a)  # noqa: E731
    if kind == "sednet-head":
        from .sednet_head import log_bins, sednet_step

        return sednet_step(model, opts["main"], src, batch, log_bins())
    if kind == "ccnn":
        x, y = src.batch(batch)
        loss, opt = F.binary_cross_entropy_with_logits(model(t(x), logits=True), t(y)), opts["main"]
    elif kind == "otb":
        d, _, tg, w = (t(a) for a in src.batch(batch))
        loss, opt = _masked_bce(model(d, logits=True), tg, w), opts["main"]
    elif stage == "confnet":
        d, rgb, tg, w = (t(a) for a in src.batch(batch))
        loss, opt = _masked_bce(model.glob(d, rgb, logits=True), tg, w), opts["confnet"]
    else:
        d, rgb, tg, w = (t(a) for a in src.batch(batch))
        model.local.eval()
        model.glob.eval()
        with torch.no_grad():
            loc, glo = model.local(F.pad(d, (4, 4, 4, 4))), model.glob(d, rgb)
        p = lambda a: F.pad(a, (4, 4, 4, 4))  # noqa: E731
        loss, opt = _masked_bce(model.fusion(p(d), p(loc), p(glo), logits=True), tg, w), opts["fusion"]
    opt.zero_grad()
    loss.backward()
    opt.step()
    return float(loss.item())


def stage_of(kind: str, schedule: Schedule, iteration: int) -> str:
    """The stage trained at ``iteration`` (LGC: ConfNet first, then the fusion net)."""
    if kind != "lgc":
        return kind
    return "confnet" if iteration < round(schedule.first_stage_share * schedule.iterations) else "fusion"


class _Stop:
    """Set by SIGINT / SIGTERM while training: the loop saves and returns."""

    def __init__(self):
        self.signal = None

    def __call__(self, signum, frame):
        self.signal = signal.Signals(signum).name


@contextmanager
def _stop_on_signals():
    stop = _Stop()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def resume_state(path: Path, meta: dict, schedule: Schedule, trust: bool):
    """The checkpoint at ``path`` if it exists (None otherwise), after checking it belongs to this
    training: same model, same training frames and input, same schedule up to where it stops (else
    a one-line ConfigError)."""
    if not path.is_file():
        return None
    ck = load_checkpoint(path, trust=trust, backend="torch")
    old = ck.get("meta", {}) if isinstance(ck, dict) else {}
    for key, what in (("model", "model"), ("data", "training frames / input"), ("schedule", "schedule")):
        same = schedule.same_as(old.get(key)) if key == "schedule" else old.get(key) == meta.get(key)
        if not same:
            raise ConfigError(f"{path}: this checkpoint was trained with another {what}; choose another --name "
                              f"(or delete the file to start again)")
    return ck


def _save(path: Path, model, opts: dict, state: dict, meta: dict, rng: np.random.Generator) -> None:
    torch = _torch()
    blob = {"state": model.state_dict(), "opts": {k: o.state_dict() for k, o in opts.items()},
            "train": dict(state), "meta": meta,
            "rng": {"numpy": rng.bit_generator.state, "torch": torch.get_rng_state()}}
    atomic_write_with(path, lambda f: torch.save(blob, f))


def _set_lr(opts: dict, schedule: Schedule, state: dict) -> None:
    if schedule.lr_drop_at is not None and state["iteration"] >= schedule.lr_drop_at and not state.get("lr_dropped"):
        for o in opts.values():
            for g in o.param_groups:
                g["lr"] = schedule.lr * 0.1
        state["lr_dropped"] = state["iteration"]


def run_training(kind: str, frames, schedule: Schedule, ckpt: Path, meta: dict, *, minutes: Optional[float] = None,
                 save_every: float = 120.0, seed: int = 0, trust: bool = False, init_local: Optional[dict] = None,
                 progress: bool = True):
    """Train (or continue) to the schedule's end or the time budget; returns ``(model, state)``, the
    model in eval mode and the training state ``{"iteration", "elapsed_s", "stage_iters",
    "final_loss_ema", "stopped_by"}`` (``stopped_by``: None at the end, ``"minutes"``, or the signal's name)."""
    torch = _torch()
    torch.manual_seed(seed)
    model = build_model(kind)
    opts = optimizers(kind, model, schedule)
    ck = resume_state(ckpt, meta, schedule, trust)
    state = {"iteration": 0, "elapsed_s": 0.0, "stage_iters": {}, "final_loss_ema": None}
    if ck is not None:
        model.load_state_dict(ck["state"])
        for k, o in opts.items():
            o.load_state_dict(ck["opts"][k])
        state.update(ck["train"])
        torch.set_rng_state(ck["rng"]["torch"])
        print(f"resumed {ckpt} at iteration {state['iteration']:,} of {schedule.iterations:,}", flush=True)
    elif init_local is not None:
        model.local.load_state_dict(init_local)
    rng = np.random.default_rng(seed)
    if ck is not None:
        rng.bit_generator.state = ck["rng"]["numpy"]
    src = sampler(kind, frames, rng)
    budget = float("inf") if minutes is None else minutes * 60.0
    state["stopped_by"] = None
    model.train()
    from tqdm import tqdm

    bar = tqdm(total=schedule.iterations, initial=state["iteration"], unit="it", disable=not progress,
               desc=f"train {kind}", dynamic_ncols=True)
    t0, last_save, ema = time.time() - state["elapsed_s"], time.time(), state["final_loss_ema"]
    with _stop_on_signals() as stop, bar:
        while state["iteration"] < schedule.iterations and state["elapsed_s"] < budget and stop.signal is None:
            _set_lr(opts, schedule, state)
            stage = stage_of(kind, schedule, state["iteration"])
            loss = step(kind, model, opts, src, schedule.batch, stage)
            if loss == loss:  # not NaN
                ema = loss if ema is None else 0.98 * ema + 0.02 * loss
            state["iteration"] += 1
            state["stage_iters"][stage] = state["stage_iters"].get(stage, 0) + 1
            state["elapsed_s"], state["final_loss_ema"] = time.time() - t0, ema
            bar.update(1)
            if ema is not None:
                bar.set_postfix(loss=f"{ema:.4f}", refresh=False)
            if time.time() - last_save > save_every:
                _save(ckpt, model, opts, state, meta, rng)
                last_save = time.time()
        state["stopped_by"] = stop.signal or ("minutes" if state["iteration"] < schedule.iterations else None)
        _save(ckpt, model, opts, state, meta, rng)
    return model.eval(), state

