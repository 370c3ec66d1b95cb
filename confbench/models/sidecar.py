"""Model files shipped with confbench and their JSON sidecars (provenance, conventions, checksums)."""
from __future__ import annotations

import json
from pathlib import Path

from ..errors import FormatError

#: the folder of the shipped weights (package data beside this module)
PACKAGE_MODELS_DIR = Path(__file__).resolve().parent


def default_model_path(name: str) -> Path:
    """The shipped ONNX file of a built-in method (``ccnn`` -> ``confbench/models/ccnn.onnx``)."""
    return PACKAGE_MODELS_DIR / f"{name}.onnx"


def read_sidecar(model_path) -> dict:
    """The model's JSON sidecar (same stem, ``.json``) or ``{}``."""
    side = Path(model_path).with_suffix(".json")
    if not side.exists():
        return {}
    try:
        return json.loads(side.read_text())
    except (OSError, ValueError) as exc:
        raise FormatError(side, f"cannot be read as the model's JSON sidecar ({exc})") from None
