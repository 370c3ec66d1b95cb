"""The one loader of the torch files a user hands confbench: checkpoints and saved outputs (issue #38).

:func:`load_checkpoint` never runs code from the file unless the user says they trust it:

1. the file's pickles are read first by :func:`confbench.io.torchfile.check_torch_file`, whose
   allow-list holds only the names tensor layouts use; a file asking for anything else is refused
   with :class:`~confbench.errors.UnsafeFileError`, one line naming the file, the object
   (``module.qualname``) and :data:`TRUST_FLAG`, before anything in it is executed;
2. then it is loaded with ``torch.load(weights_only=True)`` (torch's own restricted unpickler;
   :data:`SAFE_GLOBALS` lists what the known layouts need beyond torch's defaults: nothing),
   giving tensors; without torch (``backend="numpy"``, or ``"auto"`` where torch is absent) with
   :func:`~confbench.io.torchfile.read_torch_file`, giving NumPy arrays, the same values.

``trust=True`` (the ``--trust-checkpoint`` flag of every command that reads one) loads with
``torch.load(weights_only=False)``, which runs the file's pickle: only for a file the user trusts;
:func:`load_record` says which way a file was read, for the sidecar or output the command writes.
Known layouts, each read without trust: PSMNet's ``pretrained_model_KITTI2015.tar`` (legacy
container, ``{"state_dict": OrderedDict}``), the baselines' training checkpoints (state dicts,
optimiser states, RNG states, plain dicts), SEDNet's ``test_outputs_<epoch>.pth`` (lists of tensors).
"""
from __future__ import annotations

import importlib.util
from pathlib import Path

from ..errors import TRUST_FLAG, ConfigError, FormatError
from .torchfile import check_torch_file, read_torch_file

#: globals allowed beyond torch's weights-only defaults; the known layouts need none
SAFE_GLOBALS: tuple = ()
BACKENDS = ("auto", "torch", "numpy")
__all__ = ["TRUST_FLAG", "SAFE_GLOBALS", "BACKENDS", "load_checkpoint", "load_record"]


def _torch_or_none(backend: str, path, why: str = "backend='torch'"):
    if backend not in BACKENDS:
        raise ConfigError(f"checkpoint backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "numpy" or (backend == "auto" and importlib.util.find_spec("torch") is None):
        return None
    try:
        import torch
    except ImportError as exc:
        raise ConfigError(f"{path}: {why} needs torch, which cannot be imported ({exc}); pip install torch") from None
    return torch


def load_checkpoint(path, trust: bool = False, backend: str = "auto"):
    """The object saved in the torch file ``path``, loaded on the CPU without running its code.

    ``backend``: ``"torch"`` (tensors), ``"numpy"`` (arrays, no torch needed) or ``"auto"``
    (torch where installed). ``trust``: load with ``torch.load(weights_only=False)`` (needs
    torch; runs the file's pickle). Raises :class:`~confbench.errors.UnsafeFileError` for a file
    that asks for a global outside the allow-list, :class:`~confbench.errors.FormatError` for
    one that is missing or not a torch file.
    """
    path = Path(path)
    if not path.is_file():
        raise FormatError(path, "checkpoint not found")
    torch = (_torch_or_none("torch", path, f"{TRUST_FLAG} (torch.load with weights_only=False)") if trust
             else _torch_or_none(backend, path))
    if trust:
        try:
            return torch.load(str(path), map_location="cpu", weights_only=False)
        except Exception as exc:
            raise FormatError(path, f"torch.load(weights_only=False) could not read it ({_last_line(exc)})") from None
    check_torch_file(path)
    if torch is None:
        return read_torch_file(path)
    try:
        with torch.serialization.safe_globals(list(SAFE_GLOBALS)):
            return torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch's own checks disagreeing with ours: say so, never load anyway
        raise FormatError(path, f"torch.load(weights_only=True) refused it ({_last_line(exc)}); "
                                f"if you trust this file, rerun with {TRUST_FLAG}") from None


def _last_line(exc: Exception) -> str:
    text = str(exc).strip()
    return (text.splitlines()[-1] if text else type(exc).__name__)[:200]


def load_record(path, trust: bool) -> dict:
    """How ``path`` was read, for a sidecar: file name, sha256 and whether its pickle was trusted."""
    from ..checksum import sha256_file

    how = ("torch.load(weights_only=False): the user trusted this file (" + TRUST_FLAG + ")" if trust else
           "without running code (confbench.io.checkpoint: allow-listed pickle, weights only)")
    return {"file": Path(path).name, "sha256": sha256_file(path), "trusted": bool(trust), "loaded": how}
