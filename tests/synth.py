"""Tiny generated datasets for runner / CLI tests (no ../shared needed)."""
from pathlib import Path

import cv2
import numpy as np

from confbench.io.pfm import write_pfm

KINDS = ("planes", "sphere", "boxes")


def make_folder_dataset(root: Path, n: int = 3, shape=(72, 104), seed: int = 0) -> Path:
    """Write n rendered frames in a `folder` layout (PNG images, PFM GT, noc mask) under root."""
    from confbench.datasets.sample import render_scene

    root = Path(root)
    for sub in ("left", "right", "gt", "noc"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    ndisp = 16
    for i in range(n):
        sc = render_scene(KINDS[i % len(KINDS)], seed=seed + i, shape=shape)
        fid = f"f{i:03d}"
        cv2.imwrite(str(root / "left" / f"{fid}.png"), cv2.cvtColor(sc["left"], cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(root / "right" / f"{fid}.png"), cv2.cvtColor(sc["right"], cv2.COLOR_RGB2BGR))
        write_pfm(root / "gt" / f"{fid}.pfm", sc["gt"].astype(np.float32))
        cv2.imwrite(str(root / "noc" / f"{fid}.png"), sc["noc"].astype(np.uint8) * 255)
        ndisp = max(ndisp, int(sc["ndisp"]))
    (root / "confbench-dataset.toml").write_text(
        'left = "left/{id}.png"\nright = "right/{id}.png"\ngt = "gt/{id}.pfm"\ngt_fmt = "pfm"\n'
        f'ndisp = {ndisp}\n[masks.noc]\npattern = "noc/{{id}}.png"\ntrue_values = [255]\n')
    return root
