"""Convert SEDNet's ``test_outputs_<epoch>.pth`` into per-frame ``.npy`` maps for confbench.

SEDNet (lly00412/SEDNet) ``main.py --save_test`` writes, at the last epoch, one
torch file holding lists (one entry per test batch, in the order of the test
file list: its test loader does not shuffle) of (B, H, W) tensors:
``disp_est`` (disparity, px), ``disp_gt``, ``uncert_est`` (log σ, σ in px).
KITTI test images are zero-padded at the top and on the right to 384 × 1248.

    python -m baselines.sednet_pth_to_npy test_outputs_000024.pth filenames/kitti15_val.txt \\
        --datapath /data/kitti2015 --out sednet_unc --disp-out sednet_disp

writes ``sednet_unc/<left stem>.npy`` (float32 log σ, confbench method
``sednet`` with ``kind=log_sigma``) and optionally ``sednet_disp/<stem>.npy``.
With ``--datapath`` the padding is removed using each left image's size
(rows from the top, columns from the right, as SEDNet's KITTI loader pads);
without it the maps are written at the saved size. Needs torch (the
``baselines`` extra); the confbench runtime never imports this.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def _frames(listfile: Path):
    lines = [ln.split() for ln in listfile.read_text().splitlines() if ln.strip()]
    return [ln[0] for ln in lines]


def _unbatch(items):
    out = []
    for t in items:
        a = t.detach().cpu().numpy() if hasattr(t, "detach") else np.asarray(t)
        if a.ndim == 2:
            a = a[None]
        if a.ndim == 4 and a.shape[1] == 1:
            a = a[:, 0]
        out.extend(np.asarray(x, np.float32) for x in a)
    return out


def convert(pth: Path, listfile: Path, out: Path, datapath: Path = None, disp_out: Path = None) -> int:
    """Read ``pth`` with torch and write its maps (:func:`convert_saved`); returns the frame count."""
    import torch

    saved = torch.load(pth, map_location="cpu", weights_only=False)
    return convert_saved(saved, pth, listfile, out, datapath, disp_out)


def convert_saved(saved, pth: Path, listfile: Path, out: Path, datapath: Path = None, disp_out: Path = None) -> int:
    """Write the maps of a loaded ``test_outputs`` dict (lists of (B, H, W) tensors or arrays): one
    per frame of ``listfile``, the KITTI padding removed when ``datapath`` is given. No torch."""
    from confbench.errors import FormatError
    from confbench.io.images import image_size

    if not isinstance(saved, dict) or not saved.get("uncert_est"):
        raise FormatError(pth, "no 'uncert_est' list: was the model gwcnet-gcs, run with --save_test?")
    lefts = _frames(listfile)
    unc = _unbatch(saved["uncert_est"])
    disp = _unbatch(saved["disp_est"]) if disp_out else None
    if len(unc) != len(lefts):
        raise FormatError(pth, f"{len(unc)} maps but {listfile} lists {len(lefts)} frames; "
                               f"use the test list the run was made with")
    out.mkdir(parents=True, exist_ok=True)
    if disp_out:
        disp_out.mkdir(parents=True, exist_ok=True)
    for i, left in enumerate(lefts):
        u = unc[i]
        d = disp[i] if disp is not None else None
        if datapath is not None:
            h, w = image_size(Path(datapath) / left)
            if u.shape[0] < h or u.shape[1] < w:
                raise FormatError(pth, f"map {i} is {u.shape} but {left} is {h}x{w}")
            top = u.shape[0] - h
            u = u[top:, :w]
            d = d[top:, :w] if d is not None else None
        stem = Path(left).stem
        np.save(out / f"{stem}.npy", np.ascontiguousarray(u, np.float32))
        if d is not None:
            np.save(disp_out / f"{stem}.npy", np.ascontiguousarray(d, np.float32))
    return len(lefts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pth", type=Path)
    ap.add_argument("listfile", type=Path, help="SEDNet's test file list (left right [disp] per line)")
    ap.add_argument("--out", type=Path, required=True, help="folder for <stem>.npy log sigma maps")
    ap.add_argument("--datapath", type=Path, default=None, help="dataset root, to remove KITTI padding")
    ap.add_argument("--disp-out", type=Path, default=None, help="also write the disparities here")
    a = ap.parse_args(argv)
    n = convert(a.pth, a.listfile, a.out, a.datapath, a.disp_out)
    print(f"wrote {n} log-sigma maps to {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
