"""Golden outputs of the field's own evaluation scripts, for tests/test_reference_goldens.py.

Runs, UNMODIFIED, LAF-Net's ``LAF/evaluate.py`` and SEDNet's ``post_process/generate_statistic.py``
(both from a checkout of github.com/lly00412/SEDNet; never committed) on small GENERATED inputs
(two bundled procedural scenes, 96 x 128, SGBM disparity quantised like a KITTI PNG, GT quantised
like a KITTI PNG, four confidence measures with many ties) and writes into tests/golden/reference_scripts/:

    inputs.npz                 what both scripts were given (and what the test gives confbench)
    laf_<method>.txt           evaluate.py's stdout (per-image AUC, Avg. AUC, Opt. AUC)
    laf_<method>_values.json   the same figures at full precision (the script's globals, capture.py)
    poggi_<method>_values.json AUC.py's avg_AUC / opt_AUC / avg_badt and per-image lists, likewise
    sednet_<method>.txt        generate_statistic.py's statistic/test/statistic.txt
    PROVENANCE.md              repository, commit, command, library versions

Also Bologna's ``AUC.py`` (github.com/mattpoggi/self-adapting-confidence) for the ``poggi`` preset.

Usage (torch is needed only here, never by the tests):
    python -m venv --system-site-packages /tmp/refenv && /tmp/refenv/bin/pip install torch==2.13.0 prettytable scikit-learn progressbar2
    SEDNET_REPO=/path/to/SEDNet-checkout POGGI_REPO=/path/to/self-adapting-confidence-checkout \
        /tmp/refenv/bin/python benchmarks/reference_checks/make_goldens.py

Stand-ins as in run_laf.py / run_sednet.py: LAF's models.py returns the map under test (no LAF-Net
weights), torchvision/datasets are empty modules, the cost volume file is sparse (unused by the AUC);
numpy 2 shims ``np.int = int`` and ``np.trapz = np.trapezoid`` (same arithmetic). The SEDNet script's
--uncert path is used (its --conf path fails while plotting): uncert_est = an affine map of
-confidence into [-2, 2]; confbench is given -exp(uncert_est), the script's own S.
"""
import contextlib
import io
import os
import platform
import runpy
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
GOLD = ROOT / "tests" / "golden" / "reference_scripts"
WORK = Path(os.environ.get("REFCHECK", "/tmp/refcheck-golden"))
REPO = Path(os.environ["SEDNET_REPO"])
METHODS = ("da", "med", "var", "ddcv")
#: capture.py runs a script unmodified and keeps these globals at full precision (its prints round)
CAPTURE = Path(__file__).resolve().parent / "capture.py"
LAF_VALUES = "avg_AUC,opt_AUC,avg_b3,AUCs,opts,b3s"
POGGI_VALUES = "avg_AUC,opt_AUC,avg_badt,AUCs,opts,badts"
SHAPE = (96, 128)


def git(*a):
    return subprocess.run(["git", *a], cwd=REPO, capture_output=True, text=True, check=True).stdout.strip()


def show(path: str) -> str:
    """A file of the checkout (a bare mirror or a work tree)."""
    p = REPO / path
    return p.read_text() if p.is_file() else git("show", f"HEAD:{path}")


def make_inputs() -> dict:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from confbench.datasets.sample import render_scene
    from confbench.frame import Inputs
    from confbench.inputs.matchers import compute_matcher
    from confbench.methods import get_method
    from confbench.metrics.protocol import prepare_confidence
    from confbench.reldepth.simulated import simulate_reldepth

    z = {}
    for i, kind in enumerate(("boxes", "planes")):
        fid = f"f{i:03d}"
        s = render_scene(kind, seed=11 + i, shape=SHAPE)
        g = s["gt"].astype(np.float64)
        gt = np.where(np.isfinite(g) & (g > 0), np.round(g * 256) / 256, np.nan).astype(np.float32)
        m = compute_matcher("sgbm", s["left"], s["right"], int(s["ndisp"]), with_right=True, with_stack=False)
        q = lambda d: np.where(np.isfinite(d) & (d > 0), np.round(d * 256) / 256, np.nan).astype(np.float32)  # noqa: E731
        disp, rdisp = q(m.disparity), q(m.right_disparity)
        inp = Inputs(disparity=disp, right_disparity=rdisp, left_image=s["left"], frame_id=fid, dataset="golden",
                     input_name="sgbm", ndisp=int(s["ndisp"]))
        inp.reldepth = simulate_reldepth(gt, strength=0.3, seed=i)
        z[f"{fid}/left"] = s["left"]
        z[f"{fid}/gt"] = gt
        z[f"{fid}/disp"] = disp
        for n in METHODS:
            meth = get_method(n)
            c = np.asarray(meth(inp), np.float32)
            c = prepare_confidence(c if meth.higher_is_better else -c).reshape(c.shape).astype(np.float64)
            fin = np.isfinite(c)
            c[~fin] = c[fin].min() - 1 if fin.any() else 0   # the scripts cannot rank non-finite values
            z[f"{fid}/conf/{n}"] = c.astype(np.float32)
    return z


def run_laf(z, fids):
    import torch

    laf = WORK / "laf"
    shutil.rmtree(laf, ignore_errors=True)
    (laf / "LAF").mkdir(parents=True)
    for f in ("__init__.py", "evaluate.py", "lossfunc.py", "models.py", "datasets.py"):
        (laf / "LAF" / f).write_text(show(f"LAF/{f}"))
    stubs = laf / "stubs"
    (stubs / "torchvision" / "transforms").mkdir(parents=True)
    for f in ("torchvision/__init__.py", "torchvision/transforms/__init__.py",
              "torchvision/transforms/functional.py", "datasets.py"):
        (stubs / f).write_text("")
    (stubs / "models.py").write_text(
        "import os\nimport numpy as np\nimport torch\n\n\nclass LAFNet_CVPR2019(torch.nn.Module):\n"
        "    def __init__(self):\n        super().__init__()\n        self._z = np.load(os.environ['CONF_NPZ'])\n"
        "        self._i = 0\n\n    def forward(self, cost, disp, imag):\n        c = self._z[str(self._i)]\n"
        "        self._i += 1\n        return torch.from_numpy(c)[None, None]\n")
    (stubs / "sitecustomize.py").write_text("import numpy as np\nif not hasattr(np, 'trapz'):\n    np.trapz = np.trapezoid\n")
    run = laf / "run"
    kd = run / "KITTI-data" / "2015"
    for d in ("left", "mccnn", "training/disp_occ_0"):
        (kd / d).mkdir(parents=True)
    (run / "saved_models").mkdir()
    torch.save({}, run / "saved_models" / "LAFNet_CVPR2019_networks.pth")
    for f in fids:
        cv2.imwrite(str(kd / "left" / f"{f}.png"), cv2.cvtColor(z[f"{f}/left"], cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(kd / "training/disp_occ_0" / f"{f}.png"),
                    np.round(np.nan_to_num(z[f"{f}/gt"], nan=0.0) * 256).astype(np.uint16))
        cv2.imwrite(str(kd / "mccnn" / f"{f}.png"), np.round(np.nan_to_num(z[f"{f}/disp"], nan=0.0) * 256).astype(np.uint16))
        h, w = SHAPE
        with open(kd / "mccnn" / f"{f}.bin", "wb") as fh:
            fh.truncate(228 * h * w * 4)
    env = dict(os.environ, PYTHONPATH=f"{laf}:{stubs}", OMP_NUM_THREADS="1")
    for m in METHODS:
        np.savez(laf / f"conf_{m}.npz", **{str(i): z[f"{f}/conf/{m}"] for i, f in enumerate(fids)})
        env["CONF_NPZ"] = str(laf / f"conf_{m}.npz")
        r = subprocess.run([sys.executable, str(CAPTURE), str(GOLD / f"laf_{m}_values.json"), LAF_VALUES,
                            "--module", "LAF.evaluate"], cwd=run, env=env, capture_output=True, text=True)
        if r.returncode:
            raise SystemExit(r.stderr[-3000:])
        (GOLD / f"laf_{m}.txt").write_text(r.stdout)


def run_sednet(z, fids):
    import torch

    if not hasattr(np, "int"):
        np.int = int
    if not hasattr(np, "trapz"):
        np.trapz = np.trapezoid
    sd = WORK / "sednet"
    shutil.rmtree(sd, ignore_errors=True)
    (sd / "post_process").mkdir(parents=True)
    script = sd / "post_process" / "generate_statistic.py"
    script.write_text(show("post_process/generate_statistic.py"))
    for m in METHODS:
        logdir = sd / f"log_{m}"
        logdir.mkdir()
        de, dg, ce = [], [], []
        for f in fids:
            c = z[f"{f}/conf/{m}"].astype(np.float64)
            lo, hi = c.min(), c.max()
            u = torch.from_numpy(((-c + hi) / max(hi - lo, 1e-30) * 4 - 2).astype(np.float32))
            z[f"{f}/sednet_u/{m}"] = u.numpy().copy()
            de.append(torch.from_numpy(np.nan_to_num(z[f"{f}/disp"], nan=0.0)[None]))
            dg.append(torch.from_numpy(z[f"{f}/gt"][None].astype(np.float32)))
            ce.append(u[None])
        # the script's S = torch.exp of the CONCATENATED tensor: computed the same way here (torch's
        # vectorised exp gives some elements other last bits than per-frame calls would, and that
        # splits or merges ties of the order the script sorts by)
        S = torch.exp(torch.cat(ce, dim=0)).numpy()
        for i, f in enumerate(fids):
            z[f"{f}/sednet_negS/{m}"] = -S[i].copy()
        torch.save({"disp_est": de, "disp_gt": dg, "uncert_est": ce}, logdir / "test_outputs_000001.pth")
        sys.argv = [str(script), "--epochs", "1", "--logdir", str(logdir), "--uncert", "--dataset", "kitti"]
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            runpy.run_path(str(script), run_name="__main__")
        shutil.copy(logdir / "statistic" / "test" / "statistic.txt", GOLD / f"sednet_{m}.txt")


def run_poggi(z, fids):
    """Bologna's AUC.py (github.com/mattpoggi/self-adapting-confidence): reads KITTI PNGs and a
    uint16 confidence PNG (value / 65535) per frame; prints 3 decimals, logs per-image AUCs."""
    repo = Path(os.environ["POGGI_REPO"])
    src = (repo / "AUC.py").read_text() if (repo / "AUC.py").is_file() else subprocess.run(
        ["git", "show", "HEAD:AUC.py"], cwd=repo, capture_output=True, text=True, check=True).stdout
    pg = WORK / "poggi"
    shutil.rmtree(pg, ignore_errors=True)
    for d in ("gt", "disp", "conf"):
        (pg / d).mkdir(parents=True)
    (pg / "AUC.py").write_text(src)
    (pg / "sitecustomize.py").write_text("import numpy as np\nif not hasattr(np, 'trapz'):\n    np.trapz = np.trapezoid\n")
    (pg / "list.txt").write_text("".join(f"{f}.png\n" for f in fids))
    for f in fids:
        cv2.imwrite(str(pg / "gt" / f"{f}.png"), np.round(np.nan_to_num(z[f"{f}/gt"], nan=0.0) * 256).astype(np.uint16))
        cv2.imwrite(str(pg / "disp" / f"{f}.png"), np.round(np.nan_to_num(z[f"{f}/disp"], nan=0.0) * 256).astype(np.uint16))
        (pg / "conf" / f).mkdir()
        for m in METHODS:
            c = z[f"{f}/conf/{m}"].astype(np.float64)
            q = np.round((c - c.min()) / max(c.max() - c.min(), 1e-30) * 65535).astype(np.uint16)
            cv2.imwrite(str(pg / "conf" / f / f"{m}.png"), q)
            z[f"{f}/poggi_conf/{m}"] = q.astype(np.float32) / (256. * 256. - 1)   # what the script reads
    env = dict(os.environ, PYTHONPATH=str(pg))
    for m in METHODS:
        r = subprocess.run([sys.executable, str(CAPTURE), str(GOLD / f"poggi_{m}_values.json"), POGGI_VALUES,
                            "--path", "AUC.py", "--gt_path", "gt", "--disp_path", "disp", "--conf_path", "conf",
                            "--conf_name", m, "--dataset", "list.txt", "--logfile", f"log_{m}.txt"],
                           cwd=pg, env=env, capture_output=True, text=True)
        if r.returncode:
            raise SystemExit(r.stderr[-3000:])
        (GOLD / f"poggi_{m}.txt").write_text(r.stdout)
        shutil.copy(pg / f"log_{m}.txt", GOLD / f"poggi_{m}_log.txt")
    return subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True).stdout.strip()


def main():
    import importlib.metadata as md

    import torch

    GOLD.mkdir(parents=True, exist_ok=True)
    WORK.mkdir(parents=True, exist_ok=True)
    z = make_inputs()
    fids = sorted({k.split("/")[0] for k in z})
    run_laf(z, fids)
    run_sednet(z, fids)
    poggi_commit = run_poggi(z, fids)
    np.savez_compressed(GOLD / "inputs.npz", **{k: v for k, v in z.items() if not k.endswith("/left")})
    vers = {p: md.version(p) for p in ("numpy", "scikit-image", "prettytable", "scikit-learn", "matplotlib")}
    (GOLD / "PROVENANCE.md").write_text(f"""# Golden outputs of LAF-Net's evaluate.py and SEDNet's generate_statistic.py

Produced by `benchmarks/reference_checks/make_goldens.py` (its docstring has the command and the stand-ins).

- repository: https://github.com/lly00412/SEDNet, commit {git('rev-parse', 'HEAD')}
  (`LAF/evaluate.py` = LAF-Net's evaluation as shipped in SEDNet's repository; `post_process/generate_statistic.py`)
- scripts run unmodified: `python -m LAF.evaluate` (cwd = a KITTI-like folder of the inputs) and
  `generate_statistic.py --epochs 1 --logdir LOG --uncert --dataset kitti`
- inputs: two procedural scenes of confbench's bundled sample (render_scene boxes/planes, seeds 11/12,
  {SHAPE[0]}x{SHAPE[1]}), SGBM disparity and GT quantised to 1/256 (KITTI PNG), methods {', '.join(METHODS)}
  (non-finite confidences replaced by min - 1); `inputs.npz` holds exactly what the scripts were given
  (`<frame>/gt`, `<frame>/disp` with NaN holes = 0 px in the PNGs, `<frame>/conf/<m>`, and for SEDNet
  `<frame>/sednet_u/<m>` = uncert_est and `<frame>/sednet_negS/<m>` = -S, the script's own
  S = torch.exp(torch.cat(uncert_est)), computed by the same call on the same concatenated tensor)
- outputs: `laf_<m>.txt` = evaluate.py's stdout; `sednet_<m>.txt` = the script's statistic/test/statistic.txt;
  `laf_<m>_values.json` / `poggi_<m>_values.json` = the scripts' own globals at full precision (float64 repr),
  read after the unmodified script ran under `benchmarks/reference_checks/capture.py` (runpy: `--module
  LAF.evaluate`, `--path AUC.py`), since both print only 2-6 (LAF) or 3 (AUC.py) decimals
- Bologna's `AUC.py`: https://github.com/mattpoggi/self-adapting-confidence, commit {poggi_commit}, run unmodified as
  `python capture.py ... --path AUC.py --gt_path gt --disp_path disp --conf_path conf --conf_name <m> --dataset list.txt --logfile log_<m>.txt`
  on the same GT / disparity PNGs and a uint16 PNG of each confidence (min-max to 0..65535;
  `<frame>/poggi_conf/<m>` = that PNG / 65535 as the script reads it); `poggi_<m>.txt` = its stdout,
  `poggi_<m>_log.txt` = its per-image log (progressbar2 {md.version('progressbar2')})
- versions: Python {platform.python_version()}, torch {torch.__version__}, """
                                          + ", ".join(f"{k} {v}" for k, v in vers.items()) + "\n")
    print("written", sorted(p.name for p in GOLD.iterdir()))


if __name__ == "__main__":
    main()
