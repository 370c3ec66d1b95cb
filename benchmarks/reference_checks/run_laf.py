"""Run LAF-Net's evaluate.py UNMODIFIED (as the module LAF.evaluate, since it imports .lossfunc)
on the shared KITTI frames with confbench's SGBM disparity stored as KITTI PNGs (holes = 0) and
each method's confidence returned by a stand-in model; compare with confbench's laf preset.
Stand-ins: models.py (returns the map under test), datasets.py and torchvision (unused imports).
Non-finite confidences are replaced by min - 1 for both sides (the script itself would get NaN
percentiles from +inf values)."""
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
import os, re, sys, subprocess, json, shutil
import numpy as np
import cv2
from confbench.metrics.protocol import get_protocol, select_pixels
from confbench.metrics.pooling import CurveAccumulator


# stand-ins for what evaluate.py imports but the AUC does not use (no LAF-Net weights here)
_stubs = f"{WORK}/laf/stubs"
os.makedirs(f"{_stubs}/torchvision/transforms", exist_ok=True)
for _f in ("torchvision/__init__.py", "torchvision/transforms/__init__.py", "torchvision/transforms/functional.py",
           "datasets.py"):
    open(f"{_stubs}/{_f}", "a").close()
open(f"{_stubs}/models.py", "w").write('"""Stand-in for LAF-Net\'s models.py (no LAF-Net weights here): the "network" returns, image by\nimage in the script\'s sorted order, the confidence map under test (CONF_NPZ, key = index)."""\nimport os\nimport numpy as np\nimport torch\n\n\nclass LAFNet_CVPR2019(torch.nn.Module):\n    def __init__(self):\n        super().__init__()\n        self._z = np.load(os.environ["CONF_NPZ"])\n        self._i = 0\n\n    def forward(self, cost, disp, imag):\n        c = self._z[str(self._i)]\n        self._i += 1\n        return torch.from_numpy(c)[None, None]\n')
open(f"{_stubs}/sitecustomize.py", "w").write('# numpy 2.4 removed np.trapz; the scripts call it (same arithmetic as np.trapezoid)\nimport numpy as np\nif not hasattr(np, "trapz"):\n    np.trapz = np.trapezoid\n')
z = np.load(WORK + "/data.npz")
fids = sorted({k.split("/")[0] for k in z.files})
methods = sorted({k.split("/")[2] for k in z.files if "/conf/" in k})
run = WORK + "/laf/run"
kd = f"{run}/KITTI-data/2015"
for d in ("left", "mccnn", "training/disp_occ_0"):
    os.makedirs(f"{kd}/{d}", exist_ok=True)
os.makedirs(f"{run}/saved_models", exist_ok=True)
for f in fids:
    shutil.copy(f"{SHARED}/data/kitti2015/training/image_2/{f}.png", f"{kd}/left/{f}.png")
    shutil.copy(f"{SHARED}/data/kitti2015/training/disp_occ_0/{f}.png", f"{kd}/training/disp_occ_0/{f}.png")
    q = np.nan_to_num(z[f"{f}/disp"], nan=0.0)
    cv2.imwrite(f"{kd}/mccnn/{f}.png", np.round(q * 256).astype(np.uint16))
    h, w = q.shape
    with open(f"{kd}/mccnn/{f}.bin", "wb") as fh:
        fh.truncate(228 * h * w * 4)               # sparse: the cost volume is not used by the AUC
import torch
torch.save({}, f"{run}/saved_models/LAFNet_CVPR2019_networks.pth")
env = dict(os.environ, PYTHONPATH=f"{WORK}/laf:{WORK}/laf/stubs", OMP_NUM_THREADS="1")
res = {}
for m in methods:
    confs = []
    for f in fids:
        c = z[f"{f}/conf/{m}"].copy()
        fin = np.isfinite(c)
        c[~fin] = c[fin].min() - 1 if fin.any() else 0
        confs.append(c.astype(np.float32))
    np.savez(f"{WORK}/laf/conf_{m}.npz", **{str(i): c for i, c in enumerate(confs)})
    env["CONF_NPZ"] = f"{WORK}/laf/conf_{m}.npz"
    out = subprocess.run([sys.executable, "-m", "LAF.evaluate"], cwd=run, env=env, capture_output=True, text=True)
    if out.returncode:
        print(out.stderr[-3000:]); raise SystemExit(1)
    per = [float(x) for x in re.findall(r"^AUC ([0-9.]+)", out.stdout, re.M)]
    avg = float(re.search(r"Avg. AUC: ([0-9.]+)", out.stdout).group(1))
    opt = float(re.search(r"Opt. AUC: ([0-9.]+)", out.stdout).group(1))
    p = get_protocol("laf")
    acc = CurveAccumulator(p)
    for f, c in zip(fids, confs):
        s = select_pixels(z[f"{f}/gt"], None, z[f"{f}/disp"], c, p)
        acc.add(s.err, s.conf, gt=s.gt)
    r = acc.result()
    res[m] = {"script_avg": avg, "script_opt": opt, "script_per_image": per, "confbench": r["auc"], "confbench_opt": r["opt_auc"]}
    print(f"{m:5s} script Avg. AUC {avg:.6f} (per image {per})  confbench laf {r['auc']:.6f} (diff {r['auc']-avg:+.1e})"
          f"  Opt. script {opt:.6f} confbench {r['opt_auc']:.6f}", flush=True)
json.dump(res, open(WORK + "/laf_result.json", "w"), indent=1)
