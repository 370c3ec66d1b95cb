"""Build the shared-KITTI inputs for the reference-script checks (SGBM disparity quantised like a
KITTI PNG, GT, oriented confidences of several methods). Output: $REFCHECK/data.npz."""
# Reference check (not a test; needs the shared data and the third-party scripts, never committed):
#   export CONFBENCH_SHARED=/path/to/shared REFCHECK=/tmp/refcheck SEDNET_REPO=/path/to/lly00412-SEDNet-checkout
#   mkdir -p $REFCHECK/sednet/post_process $REFCHECK/laf/LAF
#   cp $SEDNET_REPO/post_process/generate_statistic.py $REFCHECK/sednet/post_process/
#   cp $SEDNET_REPO/LAF/{__init__,evaluate,lossfunc,models,datasets}.py $REFCHECK/laf/LAF/
#   python -m venv --system-site-packages $REFCHECK/env && $REFCHECK/env/bin/pip install prettytable scikit-learn
#   python make_inputs.py && $REFCHECK/env/bin/python run_sednet.py && $REFCHECK/env/bin/python run_laf.py
# run_laf.py also writes the stand-ins LAF's evaluate.py imports (models.py returning the map under
# test, empty datasets.py / torchvision, a sitecustomize.py giving numpy 2.4 back np.trapz).
import os
WORK = os.environ.get("REFCHECK", "/tmp/refcheck")
SHARED = os.environ.get("CONFBENCH_SHARED", os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared"))
import os, numpy as np
os.environ.setdefault("OMP_NUM_THREADS", "1")
from confbench.datasets import get_dataset
from confbench.inputs.base import make_input
from confbench.methods import get_method
from confbench.frame import Inputs
from confbench.reldepth import make_reldepth
from confbench.metrics.protocol import prepare_confidence

root = SHARED + "/data/kitti2015"
frames = get_dataset("kitti2015").frames(root, "training")
src = make_input({"name": "sgbm"})
prior = make_reldepth("simulated")
out = {}
names = ["da", "lrc", "ddcv", "dvm", "mdd", "med", "var", "ds", "dlb"]
for f in sorted(frames, key=lambda f: f.frame_id):
    gt = f.load_gt()
    maps = src.provide(f, None)
    d = maps.disparity
    q = np.where(np.isfinite(d) & (d > 0), np.round(d * 256) / 256, np.nan).astype(np.float32)
    rq = maps.right_disparity
    if rq is not None:
        rq = np.where(np.isfinite(rq) & (rq > 0), np.round(rq * 256) / 256, np.nan).astype(np.float32)
    left = f.load_left()
    inp = Inputs(disparity=q, right_disparity=rq, left_image=left, frame_id=f.frame_id, dataset="kitti2015",
                 input_name="sgbm", ndisp=f.ndisp)
    inp.reldepth = prior.provide(f, left, gt, cache_dir=None)
    out[f"{f.frame_id}/gt"] = gt
    out[f"{f.frame_id}/disp"] = q
    for n in names:
        m = get_method(n)
        c = np.asarray(m(inp), dtype=np.float32)
        if not m.higher_is_better:
            c = -c
        out[f"{f.frame_id}/conf/{n}"] = prepare_confidence(c).reshape(c.shape)
        cc = out[f"{f.frame_id}/conf/{n}"]
        print(f.frame_id, n, "distinct values", np.unique(cc).size, "non-finite", int((~np.isfinite(cc)).sum()))
np.savez(WORK + "/data.npz", **out)
