"""Run SEDNet's post_process/generate_statistic.py UNMODIFIED (--uncert path: its --conf path
appends the D1 curve to the wrong list and then fails in plotting before writing the table) on the shared KITTI
frames, once per method, and compare with confbench's sednet preset (holes = zero, since the
script reads whatever disparity the tensor holds; here holes are 0 as in a PNG).

Shims (the script is not edited): numpy 2 lacks np.int (added as int before the script runs);
np.trapz is np.trapezoid. Non-finite confidences (holes) are replaced by min - 1 for both sides."""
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
import os, re, sys, runpy, io, contextlib, shutil, json
import numpy as np, torch
if not hasattr(np, "int"):
    np.int = int
if not hasattr(np, "trapz"):
    np.trapz = np.trapezoid      # removed in numpy 2.4; same arithmetic
from confbench.metrics.protocol import get_protocol, select_pixels
from confbench.metrics.pooling import CurveAccumulator

z = np.load(WORK + "/data.npz")
fids = sorted({k.split("/")[0] for k in z.files})
methods = sorted({k.split("/")[2] for k in z.files if "/conf/" in k})
script = WORK + "/sednet/post_process/generate_statistic.py"
res = {}
for m in methods:
    logdir = f"{WORK}/sednet/log_{m}"
    shutil.rmtree(logdir, ignore_errors=True); os.makedirs(logdir)
    de, dg, ce = [], [], []
    confs = []
    for f in fids:
        c = z[f"{f}/conf/{m}"].astype(np.float64)
        fin = np.isfinite(c)
        c[~fin] = c[fin].min() - 1 if fin.any() else 0
        lo, hi = c.min(), c.max()
        u = torch.from_numpy(((-c - (-hi)) / max(hi - lo, 1e-30) * 4 - 2).astype(np.float32))
        S = torch.exp(u)                      # what the script computes: s_est = exp(uncert_est)
        confs.append(-S.numpy())              # confbench gets the same values as a confidence
        c = u.numpy()
        d = np.nan_to_num(z[f"{f}/disp"], nan=0.0)
        de.append(torch.from_numpy(d[None])); dg.append(torch.from_numpy(z[f"{f}/gt"][None].astype(np.float32)))
        ce.append(torch.from_numpy(c[None]))
    torch.save({"disp_est": de, "disp_gt": dg, "uncert_est": ce}, f"{logdir}/test_outputs_000001.pth")
    sys.argv = [script, "--epochs", "1", "--logdir", logdir, "--uncert", "--dataset", "kitti"]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        runpy.run_path(script, run_name="__main__")
    txt = open(f"{logdir}/statistic/test/statistic.txt").read()
    rows = {l.split("|")[1].strip(): [x.strip() for x in l.split("|")[2:-1]] for l in txt.splitlines()
            if l.startswith("|") and len(l.split("|")) > 3}
    s_auc, s_d1, s_r = (float(x) for x in rows["s"][:3]); s_opt = float(rows["gt_error"][0])
    mm = re.search(r"\|\s+\|EPE-S\|\s+\|\s+([0-9.]+)\s+\|\s+([0-9.]+)", txt)
    s_match = (float(mm.group(1)), float(mm.group(2)))
    s_inl = float(re.search(r"inliers pct: ([0-9.]+)", txt).group(1))
    out = {}
    for ties in ("numpy-argsort", "exact", "sort"):
        p = get_protocol("sednet", holes="zero", ties=ties, uncertainty_stats=True)
        acc = CurveAccumulator(p)
        for f, c in zip(fids, confs):
            s = select_pixels(z[f"{f}/gt"], None, z[f"{f}/disp"], c, p)
            acc.add(s.err, s.conf, gt=s.gt)
        r = acc.result()
        out[ties] = r["auc"]
        out["opt"] = r["opt_auc"]; out["ties_at_cuts"] = r["ties_at_cuts"]
        out[ties + "_d1"] = r["auc_d1"]
        out["stats"] = {k: r[k] for k in ("pearson", "abs_epe_minus_s_mean", "abs_epe_minus_s_std", "inlier_share_soft")}
    res[m] = {"script": s_auc, "script_opt": s_opt, "script_d1": s_d1, "script_r": s_r, "script_match": s_match,
              "script_inliers_soft": s_inl, **out}
    print(f"{m:5s} script {s_auc:.6f}  numpy-argsort {out['numpy-argsort']:.6f} (diff {out['numpy-argsort']-s_auc:+.2e})"
          f"  exact {out['exact']:.4f}  sort {out['sort']:.4f}  opt script {s_opt:.6f} confbench {out['opt']:.6f}"
          f"  ties_at_cuts {out['ties_at_cuts']}\n      D1 script {s_d1:.6f} numpy-argsort {out['numpy-argsort_d1']:.6f}"
          f"  r {s_r} vs {out['stats']['pearson']:.6f}  |EPE-S| {s_match} vs {out['stats']['abs_epe_minus_s_mean']:.5f},"
          f"{out['stats']['abs_epe_minus_s_std']:.5f}  inliers {s_inl} vs {out['stats']['inlier_share_soft']:.5f}", flush=True)
json.dump(res, open(WORK + "/sednet_result.json", "w"), indent=1)
print("numpy", np.__version__)
