"""``confbench models convert NAME``: build, from files the user has, model files confbench cannot ship.

* ``ccnn-official --checkpoint DIR``: the official CCNN TF1 checkpoint ->
  ``ccnn-official.onnx`` + sidecar (numpy checkpoint reader, no TensorFlow;
  :mod:`confbench.methods.ccnn_official`), used by the ``ccnn-official`` method;
* ``pydnet++ --tflite FILE [--tf2onnx-python PY]``: the PyDNet++ TFLite file
  -> ``pydnet++.onnx`` (tf2onnx run in ``PY``, a Python with tf2onnx and
  tensorflow-cpu, then TFLite's hybrid convolutions emulated;
  :mod:`confbench.reldepth.pydnet_convert`), found by ``--reldepth auto``;
* ``sednet FILE.pth --list LIST [--datapath DIR] [--disp-out DIR] [--trust-checkpoint]``: SEDNet's
  saved test outputs -> one log σ ``.npy`` per frame of its test list, for the ``sednet`` method
  (:mod:`confbench.models.sednet_outputs`; read without running code from the file, no torch).

Model files go to the model cache: the first folder of ``$CONFBENCH_MODELS``, else
``$CONFBENCH_CACHE/models`` or ``~/.cache/confbench/models``; SEDNet's maps to
``./<FILE stem>_log_sigma``. ``--out`` (``--out-dir``) overrides. Nothing is downloaded.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

from ..errors import ConfigError

CONVERTIBLE = ("ccnn-official", "pydnet++", "sednet")


def convert_sednet(pth, listfile, out_dir=None, datapath=None, disp_out=None, trust: bool = False) -> Path:
    """``confbench models convert sednet``: SEDNet's ``test_outputs_<epoch>.pth`` -> log σ maps; returns the folder."""
    if not pth:
        raise ConfigError("models convert sednet needs the file: confbench models convert sednet "
                          "test_outputs_<epoch>.pth --list LIST (SEDNet's main.py --save_test writes it)")
    if not listfile:
        raise ConfigError(f"models convert sednet {pth}: needs --list FILE, the test file list the SEDNet run "
                          f"used (its maps are matched to its lines in order)")
    from .sednet_outputs import convert

    out = Path(out_dir) if out_dir else Path(f"{Path(pth).stem}_log_sigma")
    n = convert(pth, listfile, out, datapath, disp_out, trust=trust)
    print(f"wrote {n} log-sigma maps (sednet kind=log_sigma) to {out}", file=sys.stderr)
    return out


def convert_model(name: str, checkpoint=None, tflite=None, tf2onnx_python: Optional[str] = None,
                  out_dir=None) -> Path:
    """Convert ``name`` (one of :data:`CONVERTIBLE`) into ``out_dir`` (default: the model cache); returns the file."""
    from .registry import model_dirs

    dest = Path(out_dir) if out_dir else model_dirs()[0]
    if name == "ccnn-official":
        if not checkpoint:
            raise ConfigError("models convert ccnn-official needs --checkpoint DIR (the folder holding "
                              "CCNN.model-595140.index and .data-00000-of-00001, or that prefix)")
        from .ccnn_official import convert

        return convert(checkpoint, dest)
    if name in ("pydnet++", "pydnet++-onnx"):
        if not tflite:
            raise ConfigError("models convert pydnet++ needs --tflite FILE (optimized_pydnet++.tflite; "
                              "`confbench models fetch pydnet++` downloads it)")
        if not Path(tflite).is_file():
            raise ConfigError(f"{tflite}: TFLite file not found")
        from .registry import get_entry
        from .pydnet_convert import convert_pydnet

        out = dest / get_entry("pydnet++-onnx")["filename"]
        n = convert_pydnet(tflite, out, tf2onnx_python or sys.executable)
        from ..atomic import atomic_write_json
        from ..checksum import sha256_file

        atomic_write_json(out.with_suffix(".json"), {
            "name": "pydnet++-onnx", "sha256": sha256_file(out),
            "source": {"file": Path(tflite).name, "sha256": sha256_file(tflite),
                       "sha256_matches_registry": sha256_file(tflite) == get_entry("pydnet++")["sha256"]},
            "converted_with": "tf2onnx (opset 17) + confbench.reldepth.pydnet_convert.emulate_hybrid_convs",
            "hybrid_convolutions_emulated": n, "licence": get_entry("pydnet++-onnx")["licence"]})
        return out
    raise ConfigError(f"models convert: unknown model '{name}'; convertible: {', '.join(CONVERTIBLE)}")


def cmd_convert(args) -> int:
    """CLI handler (``confbench models convert NAME ...``)."""
    if not args.name:
        raise ConfigError(f"models convert needs a model name: {', '.join(CONVERTIBLE)}")
    if args.name == "sednet":
        print(convert_sednet(getattr(args, "file", None) or getattr(args, "checkpoint", None),
                             getattr(args, "list", None), getattr(args, "out_dir", None),
                             getattr(args, "datapath", None), getattr(args, "disp_out", None),
                             trust=getattr(args, "trust_checkpoint", False)))
        return 0
    p = convert_model(args.name, checkpoint=getattr(args, "checkpoint", None), tflite=getattr(args, "tflite", None),
                      tf2onnx_python=getattr(args, "tf2onnx_python", None), out_dir=getattr(args, "out_dir", None))
    print(p)
    return 0
