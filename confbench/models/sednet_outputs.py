"""SEDNet's saved test outputs (``test_outputs_<epoch>.pth``) -> one ``.npy`` map per frame.

SEDNet (lly00412/SEDNet) ``main.py --save_test`` writes, at the last epoch, one torch file
holding lists (one entry per test batch, in the order of the test file list: its test loader
does not shuffle) of (B, H, W) tensors: ``disp_est`` (disparity, px), ``disp_gt``,
``uncert_est`` (log σ, σ in px). KITTI test images are zero-padded at the top and on the right
to 384 × 1248. :func:`convert` writes ``<out>/<left stem>.npy`` (float32 log σ, for the
``sednet`` method with ``kind="log_sigma"``), optionally ``<disp_out>/<stem>.npy``, and
``<out>/sednet_outputs.json`` (the source file's sha256, how it was loaded, the frame count).
With ``datapath`` the padding is removed using each left image's size (rows from the top,
columns from the right, as SEDNet's KITTI loader pads); without it the maps keep the saved size.

The file is read by :func:`confbench.io.checkpoint.load_checkpoint`: no code in it runs unless
``trust`` (``--trust-checkpoint``); torch is not needed. Commands: ``confbench models convert
sednet FILE.pth --list LIST --out DIR`` and ``python -m baselines.sednet_pth_to_npy``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ConfigError, FormatError
from ..io.checkpoint import load_checkpoint, load_record
from ..io.images import image_size

RECORD = "sednet_outputs.json"


def frame_names(listfile) -> list:
    """The left-image paths of a SEDNet test list (``left right [disp]`` per line), in order."""
    path = Path(listfile)
    if not path.is_file():
        raise ConfigError(f"{path}: SEDNet test list not found; give the file list the run was made with")
    return [ln.split()[0] for ln in path.read_text().splitlines() if ln.strip()]


def unbatch(items, path=None, key: str = "uncert_est") -> list:
    """A list of (B, H, W) / (B, 1, H, W) / (H, W) batches (tensors or arrays) -> float32 (H, W) maps."""
    out = []
    for t in items:
        if hasattr(t, "detach") and hasattr(t, "numpy"):
            a = t.detach().cpu().numpy()
        elif isinstance(t, np.ndarray):
            a = t
        else:
            raise FormatError(path, f"'{key}' holds a {type(t).__name__}, expected tensors of maps")
        if a.ndim == 2:
            a = a[None]
        if a.ndim == 4 and a.shape[1] == 1:
            a = a[:, 0]
        if a.ndim != 3:
            raise FormatError(path, f"'{key}' holds a batch of shape {a.shape}, expected (B, H, W)")
        out.extend(np.asarray(x, np.float32) for x in a)
    return out


def convert_saved(saved, pth, listfile, out, datapath=None, disp_out=None) -> int:
    """Write the maps of a loaded ``test_outputs`` dict (lists of (B, H, W) tensors or arrays): one
    per frame of ``listfile``, the KITTI padding removed when ``datapath`` is given; returns the count."""
    if not isinstance(saved, dict) or not isinstance(saved.get("uncert_est"), (list, tuple)) or not saved["uncert_est"]:
        raise FormatError(pth, "no 'uncert_est' list: was the model gwcnet-gcs, run with --save_test?")
    lefts = frame_names(listfile)
    unc = unbatch(saved["uncert_est"], pth)
    if disp_out and not isinstance(saved.get("disp_est"), (list, tuple)):
        raise FormatError(pth, "no 'disp_est' list to write to the disparity folder")
    disp = unbatch(saved["disp_est"], pth, "disp_est") if disp_out else None
    if disp is not None and len(disp) != len(unc):
        raise FormatError(pth, f"{len(disp)} disparities but {len(unc)} uncertainty maps")
    if len(unc) != len(lefts):
        raise FormatError(pth, f"{len(unc)} maps but {listfile} lists {len(lefts)} frames; "
                               f"use the test list the run was made with")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if disp_out:
        Path(disp_out).mkdir(parents=True, exist_ok=True)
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
            np.save(Path(disp_out) / f"{stem}.npy", np.ascontiguousarray(d, np.float32))
    return len(lefts)


def convert(pth, listfile, out, datapath=None, disp_out=None, trust: bool = False) -> int:
    """Load ``pth`` safely (:func:`~confbench.io.checkpoint.load_checkpoint`), write its maps
    (:func:`convert_saved`) and ``<out>/sednet_outputs.json``; returns the frame count."""
    from ..atomic import atomic_write_json

    saved = load_checkpoint(pth, trust=trust)
    n = convert_saved(saved, pth, listfile, out, datapath, disp_out)
    atomic_write_json(Path(out) / RECORD, {
        "converted": "SEDNet test outputs: uncert_est (log sigma, px) per frame of the test list",
        "source": load_record(pth, trust), "list": Path(listfile).name, "frames": n,
        "padding_removed": datapath is not None, "disparities_written": bool(disp_out)})
    return n
