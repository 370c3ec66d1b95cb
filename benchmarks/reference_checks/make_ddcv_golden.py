"""Golden outputs of the DDCV authors' own code (github.com/CwLiuzzZ/Un-ViTAStereo; never committed)
for tests/test_ddcv_vs_authors.py: their vote function ``LoRa_Window_Vote_test``, their gradient
threshold, their ``tensor_warp`` and the LR quantile mask, run on a small GENERATED input.

Inputs: a bundled procedural scene (render_scene "boxes", seed 3, 128 x 256), OpenCV SGBM left and
right disparities (0 = invalid, as the authors' maps), and a smooth relative depth (the GT
disparity Gaussian-blurred, sigma 4). Output: tests/golden/ddcv_authors/{golden.npz, PROVENANCE.md}.

Usage (torch only here, never in the tests):
    python -m venv --system-site-packages /tmp/refenv && /tmp/refenv/bin/pip install torch==2.13.0
    git -C UNVITA_MIRROR archive HEAD toolkit | tar -x -C /tmp/unvita
    UNVITA=/tmp/unvita UNVITA_COMMIT=<sha> /tmp/refenv/bin/python benchmarks/reference_checks/make_ddcv_golden.py
"""
import os
import re
import platform
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
GOLD = ROOT / "tests" / "golden" / "ddcv_authors"
UNVITA = Path(os.environ["UNVITA"])


def inputs():
    from confbench.datasets.sample import render_scene

    s = render_scene("boxes", seed=3, shape=(128, 256))
    L = cv2.cvtColor(s["left"], cv2.COLOR_RGB2GRAY)
    R = cv2.cvtColor(s["right"], cv2.COLOR_RGB2GRAY)
    nd = int(np.ceil(s["ndisp"] / 16) * 16)
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=nd, blockSize=5, P1=200, P2=800,
                                 uniquenessRatio=5, disp12MaxDiff=-1)
    dl = sgbm.compute(L, R).astype(np.float32) / 16
    dr = sgbm.compute(R[:, ::-1].copy(), L[:, ::-1].copy())[:, ::-1].astype(np.float32) / 16
    dl[dl <= 0] = 0
    dr[dr <= 0] = 0
    prior = cv2.GaussianBlur(s["gt"].astype(np.float32), (0, 0), 4).astype(np.float32)
    return np.ascontiguousarray(dl), np.ascontiguousarray(dr), prior


def main():
    import torch

    sys.path.insert(0, str(UNVITA))
    from toolkit.function import base_function as bf
    from toolkit.function.depth_function import depth_function as df
    from toolkit.function.depth_function import local_ranking_loss as lrl

    orig = bf.distance_weight_init
    lrl.distance_weight_init = lambda *a, **k: orig(*a, **{**k, "device": "cpu"})  # their code hard-codes cuda
    dl, dr, prior = inputs()
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a))[None, None]  # noqa: E731
    d, r = t(dl), t(prior)
    thr = (torch.abs(df.gradient_window(r, abs=False, rad=1)).mean()
           / torch.abs(df.gradient_window(d, abs=False, rad=1)).mean())
    with torch.no_grad():
        score = lrl.LoRa_Window_Vote_test(d.clone(), r, thr=thr, return_score=True)[0, 0].numpy()
        warped = df.tensor_warp(t(dr), t(dl))[0, 0].numpy()
        dense = np.where(dl > 0, dl, 1.0).astype(np.float32)
        diff = torch.abs(df.tensor_warp(t(dr), t(dense)) - t(dense))
        lr_mask = (diff > torch.quantile(diff, 0.85))[0, 0].numpy()
    commit = os.environ.get("UNVITA_COMMIT", "")
    if not re.fullmatch(r"[0-9a-f]{40}", commit):
        raise SystemExit(f"make_ddcv_golden: set UNVITA_COMMIT to the 40-hex commit of the Un-ViTAStereo checkout "
                         f"used (git -C CHECKOUT rev-parse HEAD), got {commit!r}; nothing written")
    GOLD.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(GOLD / "golden.npz", dl=dl, dr=dr, prior=prior, score=score.astype(np.float32),
                        thr=np.float64(thr), warped=warped.astype(np.float32), lr_dense=dense, lr_mask=lr_mask)
    (GOLD / "PROVENANCE.md").write_text(f"""# Golden outputs of the DDCV authors' code

Produced by `benchmarks/reference_checks/make_ddcv_golden.py` (docstring: command, inputs).

- repository: https://github.com/CwLiuzzZ/Un-ViTAStereo, commit {commit}
  (files `toolkit/function/depth_function/local_ranking_loss.py`, `depth_function.py`, `toolkit/function/base_function.py`,
  used unmodified; `distance_weight_init` is called with device="cpu" instead of its hard-coded cuda)
- calls: `thr = mean|gradient_window(prior, rad=1)| / mean|gradient_window(disp, rad=1)|`;
  `score = LoRa_Window_Vote_test(disp, prior, thr=thr, return_score=True)`; `warped = tensor_warp(dr, dl)`;
  `lr_mask = |tensor_warp(dr, dense) - dense| > torch.quantile(that, 0.85)` with dense = dl, holes = 1
- golden.npz: inputs `dl`, `dr`, `prior`, `lr_dense`; outputs `score`, `thr`, `warped`, `lr_mask`
- versions: Python {platform.python_version()}, torch {torch.__version__}, numpy {np.__version__}, OpenCV {cv2.__version__}
""")
    print("score range", score.min(), score.max(), "thr", float(thr), "valid", (dl > 0).mean())


if __name__ == "__main__":
    main()
