"""A tiny KITTI-style folder for the SEDNet converters' tests: ``n`` black left images
(``data/image_2/00000<i>_10.png``, h x w) and the stereo list file that names them."""
from pathlib import Path

import cv2
import numpy as np


def write_kitti_list(root: Path, n: int, h: int, w: int) -> Path:
    """Write the images and ``root/list.txt``; returns the list file."""
    (root / "data" / "image_2").mkdir(parents=True)
    lines = []
    for i in range(n):
        cv2.imwrite(str(root / "data" / "image_2" / f"00000{i}_10.png"), np.zeros((h, w, 3), np.uint8))
        lines.append(f"image_2/00000{i}_10.png image_3/00000{i}_10.png")
    (root / "list.txt").write_text("\n".join(lines) + "\n")
    return root / "list.txt"
