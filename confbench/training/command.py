"""``confbench train ccnn|lgc|otb|sednet-head``: train a learned baseline on the user's data, export it.

    confbench train ccnn --dataset kitti2012 --root K12 --frames first:20 --input sgbm --name k12-sgbm \\
        [--schedule quick|official] [--iterations N] [--minutes M] [--out CKPT_DIR] [--trust-checkpoint]

Steps: the frames and the input are resolved as ``confbench run`` resolves them
(:mod:`confbench.training.data`); the schedule is a named preset (:mod:`confbench.training.schedules`);
training checkpoints ``KIND@NAME.pt`` in ``--out`` (default ``<cache>/checkpoints``) every
``--save-every`` seconds, at the end and on Ctrl-C / SIGTERM, and the same command continues from it
(:mod:`confbench.training.loop`); the model is exported as ``KIND@NAME.onnx`` + sidecar into the
model cache (:mod:`confbench.training.export`) and runs as ``confbench run --methods KIND@NAME``.
Torch is the optional extra ``confbench[baselines]``: without it the command says so in one line.
"""
from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

from ..errors import TRUST_FLAG, ConfigError
from .schedules import MODELS, SCHEDULE_NAMES

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
INSTALL = "pip install 'confbench[baselines]' (torch and onnx)"


def add_subcommand(sub) -> None:
    """The ``train`` subparser."""
    t = sub.add_parser("train", help="train a learned baseline (CCNN, LGC, OTB, SEDNet's head) on a dataset; export it for --methods")
    t.add_argument("model", choices=MODELS, help="the baseline to train: " + ", ".join(MODELS))
    t.add_argument("--dataset", required=True, help="dataset adapter name (as confbench run --dataset)")
    t.add_argument("--root", default=None, help="dataset root folder")
    t.add_argument("--frames", default=None, help="frames to train on: comma-separated ids or first:N (required)")
    t.add_argument("--input", default=None, help="built-in input disparity source (e.g. sgbm, bm)")
    t.add_argument("--pred", action="append", default=[], metavar="NAME=DIR[:opts]",
                   help="or a folder of predicted disparities, as confbench run --pred")
    t.add_argument("--name", required=True, help="the model's name: it runs as --methods MODEL@NAME")
    t.add_argument("--schedule", choices=SCHEDULE_NAMES, default="quick",
                   help="quick (default): a few hundred steps to try it; official: the paper's (ccnn: 595,140 x 64, "
                        "SGD 0.003)")
    t.add_argument("--iterations", type=int, default=None, help="stop the schedule at N iterations")
    t.add_argument("--minutes", type=float, default=None, help="total training-time budget (accumulated over reruns)")
    t.add_argument("--out", default=None, help="checkpoint folder (default: <confbench cache>/checkpoints)")
    t.add_argument("--save-every", type=float, default=120.0, help="seconds between checkpoints (default 120)")
    t.add_argument("--ccnn", default=None, help="lgc: NAME of a `confbench train ccnn` checkpoint in --out (local net)")
    t.add_argument("--seed", type=int, default=0, help="seed of the sampler and the initial weights (default 0)")
    t.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    t.add_argument("--cache-dir", default=None, help="where computed inputs (sgbm, ...) are cached")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.add_argument(TRUST_FLAG, action="store_true",
                   help="load checkpoints with torch.load(weights_only=False), running their pickle (only your own "
                        "files; recorded in the sidecar)")
    t.set_defaults(func=cmd_train)


def _need_torch() -> None:
    missing = [m for m in ("torch", "onnx") if importlib.util.find_spec(m) is None]
    if missing:
        raise ConfigError(f"confbench train needs {' and '.join(missing)} (not installed): {INSTALL}")
    try:
        import torch  # noqa: F401
    except ImportError as exc:
        raise ConfigError(f"confbench train: torch cannot be imported ({exc}); {INSTALL}") from None


def _local_init(args, ckpt_dir: Path):
    """LGC's local CCNN: ``(state dict, what it was trained on)`` from ``--ccnn NAME``; (None, None) otherwise."""
    if args.model != "lgc":
        if args.ccnn:
            raise ConfigError("--ccnn applies to confbench train lgc only")
        return None, None
    if not args.ccnn:
        raise ConfigError("confbench train lgc needs --ccnn NAME: a CCNN trained first with confbench train ccnn "
                          "--name NAME (LGC's local network, frozen as in the paper)")
    from ..io.checkpoint import load_checkpoint

    ck = load_checkpoint(ckpt_dir / f"ccnn@{args.ccnn}.pt", trust=args.trust_checkpoint, backend="torch")
    return ck["state"], {"name": f"ccnn@{args.ccnn}", "iterations": ck["train"]["iteration"],
                         "data": ck["meta"]["data"], "schedule": ck["meta"]["schedule"]}


def cmd_train(args) -> int:
    """Train, checkpoint, export; exit 130 when interrupted (checkpoint saved)."""
    from ..cachedir import cache_root
    from .data import input_spec, load_training_frames, training_config
    from .schedules import get_schedule

    _need_torch()
    if not NAME_RE.match(args.name):
        raise ConfigError(f"--name {args.name!r}: use letters, digits, '.', '_' and '-' (it becomes "
                          f"{args.model}@NAME in --methods)")
    schedule = get_schedule(args.model, args.schedule, args.iterations)
    ckpt_dir = Path(args.out).expanduser() if args.out else cache_root() / "checkpoints"
    ckpt = ckpt_dir / f"{args.model}@{args.name}.pt"
    init_local, local = _local_init(args, ckpt_dir)
    cfg = training_config(args.dataset, args.root, args.frames, input_spec(args.input, args.pred))
    frames, record = load_training_frames(cfg, args.cache_dir, stack=args.model == "sednet-head")
    meta = {"model": args.model, "data": record, "schedule": schedule.to_dict(), "checkpoint": str(ckpt),
            "trusted": bool(args.trust_checkpoint), "command": "confbench " + " ".join(sys.argv[1:])}
    if local:
        meta["local_ccnn"] = local
    print(f"train {args.model}@{args.name}: {len(frames)} frame(s) of {record['dataset']} "
          f"({', '.join(f['frame'] for f in record['frames'][:6])}{' ...' if len(frames) > 6 else ''}), input "
          f"{record['input'].get('name')}, schedule {schedule.name}: {schedule.iterations:,} iterations of batch "
          f"{schedule.batch}, {schedule.optimizer} lr {schedule.lr:g}; checkpoint {ckpt}", flush=True)
    return _train_and_export(args, schedule, frames, ckpt, meta, init_local)


def _train_and_export(args, schedule, frames, ckpt: Path, meta: dict, init_local) -> int:
    import torch

    from ..models.registry import model_dirs
    from .export import export_trained
    from .loop import run_training
    from .schedules import PRESETS

    torch.set_num_threads(max(1, int(args.threads)))
    model, state = run_training(args.model, frames, schedule, ckpt, meta, minutes=args.minutes,
                                save_every=args.save_every, seed=args.seed, trust=args.trust_checkpoint,
                                init_local=init_local, progress=not args.quiet)
    where = f"iteration {state['iteration']:,} of {schedule.iterations:,}"
    if state["stopped_by"] not in (None, "minutes"):
        print(f"confbench: interrupted ({state['stopped_by']}) at {where}; checkpoint {ckpt} saved — rerun the "
              f"same command to continue", file=sys.stderr)
        return 130
    official = PRESETS.get((args.model, "official"))
    path = export_trained(args.model, args.name, model, state, meta, model_dirs()[0],
                          official.iterations if official else None)
    if state["stopped_by"] == "minutes":
        print(f"--minutes {args.minutes:g} reached at {where}: exported as it is; rerun with more --minutes "
              f"to continue", flush=True)
    print(f"wrote {path} ({where}); evaluate it with: confbench run --methods {args.model}@{args.name} "
          f"(not on its training frames)", flush=True)
    return 0
