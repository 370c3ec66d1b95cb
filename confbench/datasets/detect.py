"""``confbench run --root DIR`` without ``--dataset``: which known layout is at DIR."""
from __future__ import annotations

from pathlib import Path
from typing import Tuple

from ..errors import ConfbenchError, ConfigError
from .base import get_dataset

#: tried in this order (families resolve to their member); the recursive TartanAir scan last
CANDIDATES = ("kitti", "middlebury", "middlebury-legacy", "eth3d", "sceneflow", "folder", "tartanair")


def detect_dataset(root) -> Tuple[str, str]:
    """``(adapter name, note)`` of the layout found at ``root``: the first candidate that finds
    complete frames there (else the first that finds any); ConfigError when none does."""
    root = Path(root)
    if not root.is_dir():
        raise ConfigError(f"--root {root} does not exist or is not a folder")
    found = []
    for name in CANDIDATES:
        if name == "folder" and not (root / "confbench-dataset.toml").is_file():
            continue
        try:
            ad = get_dataset(name).resolve(root)
            frames, problems = ad.scan(root)
        except ConfbenchError:
            continue
        if frames:
            found.append((ad.name, len(frames), len(problems)))
            if not problems:
                break
    if not found:
        raise ConfigError(f"no known dataset layout at {root} (tried {', '.join(CANDIDATES)}); pass --dataset NAME "
                          f"(`confbench datasets` lists the layouts) or describe yours in {root}/confbench-dataset.toml")
    name, n, n_bad = next((f for f in found if not f[2]), found[0])
    return name, (f"--root {root}: {name} layout detected ({n} frames" + (f", {n_bad} incomplete" if n_bad else "")
                  + "); pass --dataset to choose another")
