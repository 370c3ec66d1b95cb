"""Train the CNN baselines on the non-evaluation frames of ../shared/data (CPU, resumable).

Usage::

    python -m baselines.train ccnn --out baselines/checkpoints/ccnn.pt --minutes 10
    python -m baselines.train otb  --out baselines/checkpoints/otb.pt  --minutes 18
    python -m baselines.train lgc  --out baselines/checkpoints/lgc.pt  --minutes 20 \
        --ccnn baselines/checkpoints/ccnn.pt

``--minutes`` is the *total* budget: a restarted command loads ``--out`` and
continues until the accumulated training time reaches it. ``--iterations N``
stops at N accumulated iterations instead (or as well, whichever comes first);
``--schedule official`` (CCNN) means the official checkpoint's 595,140
iterations of batch 64 with the learning rate divided by 10 after 10 of the
paper's 14 epochs (iteration 425,100), resumable::

    nohup nice -n 19 python -m baselines.train ccnn --schedule official \
        --out baselines/checkpoints/ccnn_official_schedule.pt > ccnn_train.log 2>&1 &
 A checkpoint is
written every ``--save-every`` seconds, at the end and on SIGTERM/SIGINT.
One torch thread per training (the machine is shared).

Data: :mod:`baselines.data` (frames listed in ``TRAIN_FRAMES``, SGBM input). The samplers, labels,
models and optimiser step are the package's (:mod:`confbench.training`, which ``confbench train``
uses on any dataset); this script keeps the shipped models' own schedule (Adam, wall-clock budgets)
so its running checkpoints resume unchanged.
* CCNN: random 9x9 patches centred on pixels with valid GT and valid SGBM,
  label |d - GT| <= 3, batch 64, sigmoid cross-entropy.
* LGC: stage 1 (65 % of the budget) ConfNet on 128x128 crops (masked sigmoid
  cross-entropy, same labels); stage 2 the late-fusion net with the CCNN
  (loaded from ``--ccnn``) and ConfNet frozen, on 128x128 crops.
* OTB: 128x128 crops, proxy targets from :func:`baselines.data.otb_proxy_targets`
  (P = t*a*u, Q = (1-t)(1-a)), loss = sigmoid CE on P(1-Q) weighted by P + Q.
"""
from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

import numpy as np
import torch

from confbench.errors import TRUST_FLAG, ConfbenchError
from confbench.io.checkpoint import load_checkpoint
from confbench.training.loop import step
from confbench.training.sampling import Crops, Patches

from . import data as D
from .models import CCNN, LGC, OTB

#: the official CCNN checkpoint's iteration count (batch 64) and the paper's /10 step
#: (after epoch 10 of 14: 595140 * 10 / 14)
OFFICIAL_CCNN_ITERATIONS = 595140
OFFICIAL_CCNN_LR_DROP = 425100


class Stop:
    flag = False


def _on_signal(signum, frame):
    Stop.flag = True


def _make(name, ccnn_path=None, trust: bool = False):
    if name == "ccnn":
        m = CCNN()
        return m, {"main": torch.optim.Adam(m.parameters(), lr=1e-3)}
    if name == "otb":
        m = OTB()
        return m, {"main": torch.optim.Adam(m.parameters(), lr=1e-4)}
    m = LGC()
    if ccnn_path:
        ck = load_checkpoint(ccnn_path, trust=trust, backend="torch")
        m.local.load_state_dict(ck["state"])
    return m, {"confnet": torch.optim.Adam(m.glob.parameters(), lr=1e-4),
               "fusion": torch.optim.Adam(m.fusion.parameters(), lr=1e-4)}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m baselines.train")
    ap.add_argument("model", choices=["ccnn", "lgc", "otb"])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--minutes", type=float, default=None, help="total wall-clock budget")
    ap.add_argument("--iterations", type=int, default=None, help="total iterations to reach")
    ap.add_argument("--lr-drop-at", type=int, default=None,
                    help="divide the learning rate by 10 from this iteration on")
    ap.add_argument("--schedule", choices=["official"], default=None,
                    help="ccnn: --iterations 595140 --lr-drop-at 425100 (the paper's 14 epochs, "
                         "/10 after epoch 10)")
    ap.add_argument("--log-every", type=int, default=50)
    ap.add_argument("--ccnn", type=Path, help="trained CCNN checkpoint (LGC's local net)")
    ap.add_argument("--shared", type=Path, default=None)
    ap.add_argument("--save-every", type=float, default=120.0, help="seconds")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument(TRUST_FLAG, action="store_true",
                    help="load --ccnn and the checkpoint resumed with torch.load(weights_only=False), running "
                         "their pickles: only files you trust (recorded in the checkpoint's meta)")
    a = ap.parse_args(argv)
    if a.schedule == "official":
        if a.model != "ccnn":
            ap.error("--schedule official is defined for ccnn only")
        a.iterations = a.iterations or OFFICIAL_CCNN_ITERATIONS
        a.lr_drop_at = a.lr_drop_at or OFFICIAL_CCNN_LR_DROP
    if a.minutes is None and a.iterations is None:
        ap.error("give --minutes, --iterations or --schedule")
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    try:
        model, opts = _make(a.model, a.ccnn, a.trust_checkpoint)
        ck = load_checkpoint(a.out, trust=a.trust_checkpoint, backend="torch") if a.out.exists() else None
    except ConfbenchError as exc:
        print(f"train: error: {exc}", file=sys.stderr)
        return 1
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    state = {"iteration": 0, "elapsed_s": 0.0, "losses": [], "stage_iters": {}}
    if ck is not None:
        model.load_state_dict(ck["state"])
        for k, o in opts.items():
            o.load_state_dict(ck["opts"][k])
        state = ck["train"]
        print(f"resumed {a.out}: iteration {state['iteration']}, {state['elapsed_s'] / 60:.1f} min", flush=True)
    elif a.model == "lgc" and not a.ccnn:
        ap.error("lgc needs --ccnn (the trained local network)")
    budget = float("inf") if a.minutes is None else a.minutes * 60.0
    target = a.iterations if a.iterations is not None else float("inf")
    if state["elapsed_s"] >= budget or state["iteration"] >= target:
        print("budget already reached; nothing to do")
        return 0

    def set_lr():
        if a.lr_drop_at is not None and state["iteration"] >= a.lr_drop_at and not state.get("lr_dropped"):
            for o in opts.values():
                for g in o.param_groups:
                    g["lr"] *= 0.1
            state["lr_dropped"] = state["iteration"]
            print(f"learning rate /10 at iteration {state['iteration']}", flush=True)

    rng = np.random.default_rng(a.seed + state["iteration"])
    frames = D.load_training_frames(a.shared)
    if a.model == "ccnn":
        src = Patches(frames, rng)
    elif a.model == "lgc":
        src = Crops(frames, [D.correctness_labels(f.disp, f.gt) for f in frames], rng)
    else:
        src = Crops(frames, [D.otb_proxy_targets(f.left, f.right, f.disp) for f in frames], rng)

    meta = {"model": a.model, "frames": [f.name for f in frames], "sgbm": D.SGBM_PARAMS,
            "ndisp": {f.name: f.ndisp for f in frames}, "excluded": D.EXCLUDED,
            "target_iterations": a.iterations, "lr_drop_at": a.lr_drop_at,
            "trusted_checkpoints": bool(a.trust_checkpoint) or bool((ck or {}).get("meta", {}).get("trusted_checkpoints"))}

    def save():
        tmp = a.out.with_suffix(".tmp")
        a.out.parent.mkdir(parents=True, exist_ok=True)
        torch.save({"state": model.state_dict(), "opts": {k: o.state_dict() for k, o in opts.items()},
                    "train": state, "meta": meta}, tmp)
        tmp.replace(a.out)

    t_last_save = time.time()
    t0 = time.time() - state["elapsed_s"]
    ema = None
    model.train()
    while not Stop.flag:
        el = time.time() - t0
        if el >= budget or state["iteration"] >= target:
            break
        set_lr()
        if a.model == "lgc":
            stage = "confnet" if el < 0.65 * budget else "fusion"
        else:
            stage = a.model
        lv = step(a.model, model, opts, src, 64 if a.model == "ccnn" else 2, stage)
        state["iteration"] += 1
        state["stage_iters"][stage] = state["stage_iters"].get(stage, 0) + 1
        ema = lv if ema is None else 0.98 * ema + 0.02 * lv
        state["elapsed_s"] = time.time() - t0
        if state["iteration"] % a.log_every == 0:
            state["losses"].append((state["iteration"], stage, ema))
            goal = f"{state['iteration']}/{a.iterations}" if a.iterations else f"{state['iteration']}"
            print(f"it {goal} {stage} loss(ema) {ema:.4f} "
                  f"{state['elapsed_s'] / 60:.1f}/{a.minutes or '-'} min", flush=True)
        if time.time() - t_last_save > a.save_every:
            save()
            t_last_save = time.time()
    state["final_loss_ema"] = ema if ema is not None else state.get("final_loss_ema")
    save()
    print(f"saved {a.out} at iteration {state['iteration']} ({state['elapsed_s'] / 60:.1f} min)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
