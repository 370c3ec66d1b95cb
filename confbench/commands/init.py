"""``confbench init``: write a config for the DDCV paper's grid, with the paths left to fill in.

The paper's Table II crosses four datasets (KITTI 2012, KITTI 2015, Middlebury MiddEval3, ETH3D
two-view) with four input networks (SEDNet, IGEV-Stereo, CREStereo, Un-ViTAStereo) and scores
CCNN, LGC, OTB, SEDNet's own uncertainty and DDCV under the default protocol, with a Depth
Anything V2 prior. The written file names every path through three environment variables
(``CONFBENCH_DATA``, ``CONFBENCH_PREDS``, ``CONFBENCH_PRIOR``) or for you to replace; predictions
are found as ``$CONFBENCH_PREDS/<network>/<dataset adapter>/<frame id>.pfm`` (what ``confbench
predict --out $CONFBENCH_PREDS/<network>/<adapter>`` writes) and SEDNet's log sigma maps as
``$CONFBENCH_PREDS/SEDNet-sigma/<adapter>/<frame id>.npy`` (``confbench models convert sednet``).
A path that does not exist stops ``confbench run`` before any work, naming it.
"""
from __future__ import annotations

from pathlib import Path

from ..errors import ConfigError

NETWORKS = ("SEDNet", "IGEV-Stereo", "CREStereo", "Un-ViTAStereo")
#: (label, adapter, root under $CONFBENCH_DATA, split)
DATASETS = (("KITTI 2012", "kitti2012", "kitti2012", "training"),
            ("KITTI 2015", "kitti2015", "kitti2015", "training"),
            ("Middlebury", "middlebury", "middlebury", "H"),
            ("ETH3D", "eth3d", "eth3d", None))


def template() -> str:
    """The config text (TOML)."""
    parts = ['''# The DDCV paper's Table II / III grid (written by `confbench init`; docs/configs.md).
# Fill in the paths: set CONFBENCH_DATA (the datasets), CONFBENCH_PREDS (the networks' predictions)
# and CONFBENCH_PRIOR (a Depth Anything V2 ONNX export), or replace the ${...} below.
# Predictions: ${CONFBENCH_PREDS}/<network>/<adapter>/<frame id>.pfm, e.g. written by
#   confbench predict --onnx igev.onnx --preset igev --dataset kitti2015 --root ${CONFBENCH_DATA}/kitti2015 \\
#       --out ${CONFBENCH_PREDS}/IGEV-Stereo/kitti2015
# (other files: change `pattern` / add `fmt`; padded outputs: crop = "auto"; docs/data.md).
# SEDNet's own uncertainty: ${CONFBENCH_PREDS}/SEDNet-sigma/<adapter>/<frame id>.npy (log sigma), e.g. from
#   confbench models convert sednet test_outputs_000001.pth --list filenames.txt --out ...
# Then: confbench run --config THIS_FILE --compare-paper && confbench table RUN --paper --format tex --out t.tex
description = "DDCV paper Table II / III: 4 datasets x 4 input networks"
protocol = "default"
# ccnn-official: once `confbench models convert ccnn-official --checkpoint DIR` (else use "ccnn", trained here);
# sednet: SEDNet's own uncertainty maps, bound to SEDNet's predictions (the paper's SEDNet column)
methods = ["ccnn-official", "lgc", "otb", "ddcv",
           { name = "sednet", input = "SEDNet", params = { root = "${CONFBENCH_PREDS}/SEDNet-sigma", kind = "log_sigma", pattern = "{dataset}/{id}.npy" } }]
reldepth = { type = "onnx", model = "${CONFBENCH_PRIOR}" }   # Depth Anything V2 (the paper's prior)

[timing]
warmup = 1
repeats = 3
''']
    for net in NETWORKS:
        parts.append(f'''
[[inputs]]
name = "{net}"
type = "files"
root = "${{CONFBENCH_PREDS}}/{net}"
pattern = "{{dataset}}/{{id}}.pfm"
''')
    for label, adapter, root, split in DATASETS:
        parts.append(f'''
[[datasets]]
name = "{adapter}"
label = "{label}"
root = "${{CONFBENCH_DATA}}/{root}"
{f'split = "{split}"' if split else ''}
inputs = [{", ".join(f'"{n}"' for n in NETWORKS)}]
''')
    return "".join(parts).replace("\n\n\n", "\n\n")


def cmd_init(args) -> int:
    out = Path(args.out)
    if out.exists() and not args.force:
        raise ConfigError(f"{out} exists; pass --force to overwrite it, or --out another file")
    from ..atomic import atomic_write_text

    atomic_write_text(out, template())
    print(f"written: {out} (fill in CONFBENCH_DATA, CONFBENCH_PREDS and CONFBENCH_PRIOR, then: "
          f"confbench run --config {out})")
    return 0


def add_init_parser(sub) -> None:
    p = sub.add_parser("init", help="write a config for the DDCV paper's grid (datasets x input networks), "
                                    "paths to fill in")
    p.add_argument("--out", default="confbench-paper.toml", help="the config file to write (default confbench-paper.toml)")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    p.set_defaults(func=cmd_init)
