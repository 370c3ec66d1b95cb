"""The model layer: every model file confbench runs, for inputs, methods and priors alike.

* :mod:`~confbench.models.registry` — the registry of known model files (``registry.json``:
  name, type, source, SHA-256, licence, conventions) and the local model cache (find, fetch);
* :mod:`~confbench.models.sidecar` — the weights shipped in this folder (package data:
  ``ccnn.onnx``, ``lgc.onnx``, ``otb.onnx``, ``sednet_head.onnx``, ``psmnet.onnx``, int8
  variants) and their JSON sidecars;
* :mod:`~confbench.models.sessions` — the one onnxruntime session factory;
* :mod:`~confbench.models.convert` — ``confbench models convert`` (official CCNN, PyDNet++).
"""
from .registry import fetch_model, get_entry, list_models, model_dirs, registry_names, resolve_model, where_found
from .sidecar import PACKAGE_MODELS_DIR, default_model_path, read_sidecar

__all__ = ["fetch_model", "get_entry", "list_models", "model_dirs", "registry_names", "resolve_model", "where_found",
           "PACKAGE_MODELS_DIR", "default_model_path", "read_sidecar"]
