"""ONNX export of a trained baseline and its sidecar JSON, into the user's model cache.

Graph conventions (:data:`SPEC`, read back by :mod:`confbench.methods.onnx_models` from the sidecar):

* ``ccnn``: input ``disparity`` (N,1,H,W) raw pixels (the graph divides by 255), valid
  convolutions -> output (N,1,H-8,W-8); the runtime zero-pads by 4 (``pad``);
* ``lgc``: inputs ``disparity`` (N,1,H,W) px and ``left_image`` (N,3,H,W) RGB 0-255, H, W
  multiples of 16 (``multiple``); output (N,1,H,W);
* ``otb``: input ``disparity`` (N,1,H,W) px, H, W multiples of 16; output (N,1,H,W).

All outputs are ``confidence`` in [0, 1] (sigmoid inside the graph). A model trained by
``confbench train KIND --name NAME`` is written as ``KIND@NAME.onnx`` + ``KIND@NAME.json`` in the
first model-cache folder (:func:`confbench.models.registry.model_dirs`) and runs as the method
``KIND@NAME`` (:mod:`confbench.methods.trained`).
"""
from __future__ import annotations

from pathlib import Path

from ..atomic import atomic_write_json
from ..checksum import sha256_file

SPEC = {
    "ccnn": dict(inputs=["disparity"], pad=4, multiple=1, radius=4, normalisation="raw",
                 normalisation_in_graph="disparity / 255 (the reference training loader's scaling)",
                 border="zero-pad 4 px on every side (valid 9x9 receptive field), output = input size"),
    "lgc": dict(inputs=["disparity", "left_image"], pad=0, multiple=16, radius=80, normalisation="raw",
                normalisation_in_graph="none: disparity in pixels, RGB 0-255 (as the reference); local/global "
                                       "confidences x255 into the fusion towers; the local CCNN divides by 255",
                border="zero-pad bottom/right to a multiple of 16; CCNN and fusion towers zero-pad 4 inside"),
    "otb": dict(inputs=["disparity"], pad=0, multiple=16, radius=80, normalisation="raw",
                normalisation_in_graph="none: disparity in pixels (as the reference)",
                border="zero-pad bottom/right to a multiple of 16, output cropped"),
}



def _example(name, h=64, w=80):
    import torch

    d = torch.rand(1, 1, h, w) * 60
    if name == "lgc":
        return (d, torch.rand(1, 3, h, w) * 255)
    return (d,)


def export_model(model, name: str, out: Path, opset: int = 17) -> Path:
    """Write ``model`` (eval mode) as ONNX with dynamic batch/H/W; returns the path."""
    import torch

    model = model.eval()
    ins = SPEC[name]["inputs"]
    dyn = {n: {0: "N", 2: "H", 3: "W"} for n in ins}
    dyn["confidence"] = {0: "N", 2: "Hout", 3: "Wout"}
    out.parent.mkdir(parents=True, exist_ok=True)
    import warnings

    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TracerWarning (`logits` is a constant False), exporter deprecations
        torch.onnx.export(model, _example(name), str(out), input_names=ins, output_names=["confidence"],
                          dynamic_axes=dyn, opset_version=opset, dynamo=False)
    return out



#: sednet-head's graph: SEDNet's features in, log sigma out (confbench.methods.sednet runs it)
SPEC["sednet-head"] = dict(
    inputs=["features"], maxdisp=192.0,
    input={"name": "features", "shape": [1, 6, "H", "W"],
           "definition": "confbench.methods.sednet.sednet_features: ((a-b)/maxdisp)^2 of the stack level pairs"},
    output_map={"name": "log_sigma", "shape": [1, 4, "H", "W"],
                "definition": "log sigma (px) per SEDNet list position; channel 3 = full resolution, used"},
    feature_scale_note="trained on features x maxdisp, folded into fc1.weight at export")
ARCHITECTURE = {"ccnn": "CCNN", "lgc": "LGC-Net (CCNN + ConfNet + late fusion)", "otb": "OTB U-Net",
                "sednet-head": "SEDNet uncertainty head (MLP 6-12-6-4, ELU, dropout 0.2)"}
LABELS = {"ccnn": "|d - GT| <= 3 px on pixels with valid GT and a valid input disparity (9x9 patches)",
          "lgc": "|d - GT| <= 3 px on pixels with valid GT and a valid input disparity (128x128 crops)",
          "otb": "proxy: P = texture*agreement*uniqueness, Q = (1-texture)(1-agreement); sigmoid CE on P(1-Q) "
                 "weighted by P+Q",
          "sednet-head": "SEDNet's UC loss (Laplace NLL on inliers + KL of soft error / sigma histograms) on pixels "
                         "with 0 < GT < 192 px and a finite disparity"}


def sidecar(kind: str, name: str, onnx_path: Path, state: dict, meta: dict, official_iterations) -> dict:
    """The sidecar of a model trained by ``confbench train`` (what tables and run.json read:
    ``iterations``, ``trained_on``, ``training_frames``, ``schedule``, ``paper_training``, ``sha256``)."""
    import torch

    sched = dict(meta["schedule"])
    reached = {"target_iterations": sched["iterations"], "target_batch": sched["batch"],
               "iterations_reached": state["iteration"], "preset": sched["name"],
               "optimizer": f"{sched['optimizer']} lr {sched['lr']:g}"
                            + (f" (divided by 10 from iteration {sched['lr_drop_at']:,})" if sched.get("lr_drop_at") else "")}
    if official_iterations:
        reached.update(official_target_iterations=official_iterations,
                       fraction_reached=round(state["iteration"] / official_iterations, 6))
        reached["target_iterations"] = official_iterations
        reached["preset_iterations"] = sched["iterations"]
    data = dict(meta["data"])
    local = meta.get("local_ccnn")
    if local:  # LGC's frozen local CCNN saw its own frames: they are training frames of this model too
        key = lambda f: (f["dataset"], f["frame"], f.get("root"))  # noqa: E731
        seen = {key(f) for f in data["frames"]}
        data["frames"] = data["frames"] + [f for f in local["data"]["frames"] if key(f) not in seen]
    return {
        "name": f"{kind}@{name}", "architecture": ARCHITECTURE[kind], **SPEC[kind], "outputs": ["confidence"],
        "output": ("confidence = -log sigma (px) of the full-resolution level" if kind == "sednet-head" else
                   "sigmoid confidence in [0, 1], higher = more likely |d - GT| <= 3 px"),
        "trained_on": sorted({f"{f['dataset']}/{f['frame']}" for f in data["frames"]}),
        "training_frames": data,
        "input_disparity": data["input"], "labels": LABELS[kind],
        "iterations": state["iteration"], "stage_iterations": state.get("stage_iters", {}),
        "training_minutes": round(state["elapsed_s"] / 60.0, 2), "final_training_loss": state.get("final_loss_ema"),
        "final_training_loss_note": "exponential moving average (0.98) of the batch loss at the end",
        "schedule": reached, "paper_training": sched["paper"],
        "trained_by": "confbench train", "command": meta.get("command"), "checkpoint": meta.get("checkpoint"),
        "checkpoint_trusted": bool(meta.get("trusted")), "opset": 17, "torch": torch.__version__,
        "sha256": sha256_file(onnx_path), **({"local_ccnn": local} if local else {}),
    }


def export_trained(kind: str, name: str, model, state: dict, meta: dict, out_dir: Path, official_iterations) -> Path:
    """Write ``KIND@NAME.onnx`` and its sidecar into ``out_dir`` (written to a temporary name first,
    so an interrupted export leaves the previous model whole); returns the ONNX path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    final = out_dir / f"{kind}@{name}.onnx"
    tmp = out_dir / f".{kind}@{name}.onnx.tmp"
    if kind == "sednet-head":
        from .sednet_head import FEATURE_SCALE, fold_feature_scale, onnx_from_state

        onnx_from_state(fold_feature_scale(model.state_dict(), FEATURE_SCALE), tmp)
    else:
        export_model(model, kind, tmp)
    side = sidecar(kind, name, tmp, state, meta, official_iterations)
    tmp.replace(final)
    atomic_write_json(final.with_suffix(".json"), side)
    return final
