"""Convert SEDNet's ``test_outputs_<epoch>.pth`` into per-frame ``.npy`` maps for confbench.

A thin wrapper of the installed :mod:`confbench.models.sednet_outputs` (the same as
``confbench models convert sednet FILE.pth --list LIST --out DIR``), kept for old scripts:

    python -m baselines.sednet_pth_to_npy test_outputs_000024.pth filenames/kitti15_val.txt \\
        --datapath /data/kitti2015 --out sednet_unc --disp-out sednet_disp [--trust-checkpoint]

writes ``sednet_unc/<left stem>.npy`` (float32 log σ, confbench method ``sednet`` with
``kind=log_sigma``), optionally ``sednet_disp/<stem>.npy``, and ``sednet_unc/sednet_outputs.json``
(provenance). The ``.pth`` is read without running code from it (no torch needed); a file whose
pickle asks for anything but tensors and containers is refused unless ``--trust-checkpoint``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from confbench.errors import ConfbenchError
from confbench.io.checkpoint import TRUST_FLAG
from confbench.models.sednet_outputs import convert


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pth", type=Path)
    ap.add_argument("listfile", type=Path, help="SEDNet's test file list (left right [disp] per line)")
    ap.add_argument("--out", type=Path, required=True, help="folder for <stem>.npy log sigma maps")
    ap.add_argument("--datapath", type=Path, default=None, help="dataset root, to remove KITTI padding")
    ap.add_argument("--disp-out", type=Path, default=None, help="also write the disparities here")
    ap.add_argument(TRUST_FLAG, action="store_true",
                    help="load with torch.load(weights_only=False), running the file's pickle: only a file you trust")
    a = ap.parse_args(argv)
    try:
        n = convert(a.pth, a.listfile, a.out, a.datapath, a.disp_out, trust=a.trust_checkpoint)
    except ConfbenchError as exc:
        print(f"sednet_pth_to_npy: error: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {n} log-sigma maps to {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
