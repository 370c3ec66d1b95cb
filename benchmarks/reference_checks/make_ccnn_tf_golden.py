"""Golden record of what TensorFlow's own checkpoint reader returns for the official CCNN
checkpoint (../shared/data/ccnn-official/checkpoint; the weights are not committed, only each
tensor's name, dtype, shape and the sha256 of its bytes): tests/golden/ccnn_tf/.

Usage (tensorflow only here, never in the tests):
    python -m venv /tmp/tfvenv && /tmp/tfvenv/bin/pip install tensorflow-cpu==2.21.0
    /tmp/tfvenv/bin/python benchmarks/reference_checks/make_ccnn_tf_golden.py [CHECKPOINT_PREFIX]
"""
import hashlib
import json
import os
import platform
import sys
from pathlib import Path

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")
import numpy as np  # noqa: E402
import tensorflow as tf  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
GOLD = ROOT / "tests" / "golden" / "ccnn_tf"
prefix = sys.argv[1] if len(sys.argv) > 1 else str(ROOT.parent / "shared/data/ccnn-official/checkpoint/CCNN.model-595140")
r = tf.train.load_checkpoint(prefix)
out = {}
for k in sorted(r.get_variable_to_shape_map()):
    a = np.asarray(r.get_tensor(k))
    out[k] = {"dtype": str(a.dtype), "shape": list(a.shape),
              "sha256": hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest(),
              "sum": float(a.astype(np.float64).sum()) if a.dtype.kind in "fiu" else None}
GOLD.mkdir(parents=True, exist_ok=True)
(GOLD / "tensors.json").write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
files = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(Path(prefix).parent.glob(Path(prefix).name + ".*"))}
(GOLD / "PROVENANCE.md").write_text(f"""# TensorFlow's reading of the official CCNN checkpoint

Produced by `benchmarks/reference_checks/make_ccnn_tf_golden.py` with `tf.train.load_checkpoint(prefix)`
and `get_tensor(name)` for every name of `get_variable_to_shape_map()`; tensors.json records per tensor the
dtype, the shape, the sha256 of its C-order bytes and the sum (no weights are committed).

- checkpoint: ../shared/data/ccnn-official/checkpoint/CCNN.model-595140 (CCNN reference implementation,
  Poggi & Mattoccia, BMVC 2016), file sha256: {json.dumps(files)}
- versions: Python {platform.python_version()}, tensorflow {tf.__version__}, numpy {np.__version__}
""")
print(len(out), "tensors")
