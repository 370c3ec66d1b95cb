"""Golden outputs of the torch PSMNet (baselines/psmnet.py) with the authors' KITTI 2015 checkpoint
(../shared/models/psmnet-kitti2015/pretrained_model_KITTI2015.tar), for tests/test_psmnet.py: the
bundled ONNX must give the torch model's disparity and softmax statistics on the same input.

Input: a bundled procedural scene (render_scene "planes", seed 5, 128 x 256). Output:
tests/golden/psmnet_torch/{golden.npz, PROVENANCE.md}: the input pair, the torch disparity and
statistics with align_corners=True (the reference's behaviour) and the disparity with
align_corners=False (the trap: a ~1 px shift).

Usage (torch only here, never in the tests):
    /tmp/refenv/bin/python benchmarks/reference_checks/make_psmnet_golden.py [CHECKPOINT]
"""
import hashlib
import platform
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from baselines.psmnet import PSMNetWithConfidence, distribution_stats, load_psmnet, normalise, pad_for_psmnet, predict_torch  # noqa: E402

from confbench.datasets.sample import render_scene  # noqa: E402
from confbench.io.checkpoint import load_checkpoint  # noqa: E402

GOLD = ROOT / "tests" / "golden" / "psmnet_torch"
ckpt = Path(sys.argv[1] if len(sys.argv) > 1 else ROOT.parent / "shared/models/psmnet-kitti2015/pretrained_model_KITTI2015.tar")
torch.set_num_threads(2)
s = render_scene("planes", seed=5, shape=(128, 256))
left, right = s["left"], s["right"]
ck = load_checkpoint(ckpt, backend="torch")  # no code from the file runs (issue #38)
net = load_psmnet(ck, align_corners=True)
L, top = pad_for_psmnet(normalise(left))
R, _ = pad_for_psmnet(normalise(right))
with torch.no_grad():
    outs = PSMNetWithConfidence(net, with_logits=False)(torch.from_numpy(L), torch.from_numpy(R))
res = {n: np.ascontiguousarray(o[0].numpy()[top:, :left.shape[1]]).astype(np.float32)
       for n, o in zip(PSMNetWithConfidence.OUTPUTS, outs)}
wrong = predict_torch(load_psmnet(ck, align_corners=False), left, right)
# distribution_stats (torch) on hand-made logits: far tails that underflow, a plateau
rng = np.random.default_rng(3)
logits = rng.normal(0, 4, (1, 192, 5, 6)).astype(np.float32)
logits[0, :, 0, 0] = -50.0
logits[0, 40, 0, 0] = 10.0
logits[0, 41:43, 0, 1] = 20.0
st = {f"stats_torch_{k}": v.numpy()[0] for k, v in distribution_stats(torch.from_numpy(logits)).items()}
GOLD.mkdir(parents=True, exist_ok=True)
np.savez_compressed(GOLD / "golden.npz", left=left, right=right, gt=s["gt"].astype(np.float32),
                    wrong_disparity=wrong.astype(np.float32), stats_logits=logits, **st,
                    **{f"torch_{k}": v for k, v in res.items()})
sha = hashlib.sha256(ckpt.read_bytes()).hexdigest()
(GOLD / "PROVENANCE.md").write_text(f"""# Golden outputs of the torch PSMNet

Produced by `benchmarks/reference_checks/make_psmnet_golden.py`: baselines/psmnet.py's `PSMNet`
(load_psmnet, strict state-dict load) with the authors' checkpoint, wrapped in `PSMNetWithConfidence`
(disparity, peak, entropy, ratio, std, mad), input padded by `pad_for_psmnet` and cropped back.

- checkpoint: pretrained_model_KITTI2015.tar (github.com/JiaRenChang/PSMNet, KITTI 2015), sha256 {sha}
- input: confbench's bundled procedural scene render_scene("planes", seed=5, shape=(128, 256))
- golden.npz: `left`, `right`, `gt`, `torch_<output>` (align_corners=True), `wrong_disparity` (align_corners=False);
  `stats_logits` (1 x 192 x 5 x 6, numpy seed 3, tails at -50, a plateau) and `stats_torch_<k>` = distribution_stats(logits)
- versions: Python {platform.python_version()}, torch {torch.__version__}, numpy {np.__version__}
""")
print({k: (float(v.min()), float(v.max())) for k, v in res.items()}, "wrong-right mean", float((wrong - res["disparity"]).mean()))
