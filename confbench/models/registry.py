"""The registry of model files confbench knows (monocular relative-depth networks, converted
weights), and the local model cache.

Entries live in ``confbench/models/registry.json`` (name, type ``onnx`` /
``tflite``, source URL, expected SHA-256, licence, input/output
conventions). Nothing is ever downloaded implicitly:

* :func:`list_models` — the entries (with whether each is present locally);
* :func:`fetch_model` — download one entry into the model cache *when asked*,
  verifying its SHA-256 (atomic: a download that fails or does not match is
  removed and never appears under the final name). An entry whose checksum is
  unknown (``"sha256": null`` — the Depth Anything V2 entry, whose checksum
  could not be verified offline) is refused unless the caller passes
  ``sha256=...`` (the CLI's ``--sha256``), so an unverified file is never
  installed silently;
* :func:`resolve_model` — offline: a local path, or an entry found in the
  cache folders; otherwise a :class:`~confbench.errors.ConfigError` saying
  how to fetch it;

Model cache: ``$CONFBENCH_MODELS`` (may list several folders separated by
``os.pathsep``; downloads go to the first) or else
``$CONFBENCH_CACHE/models`` or ``~/.cache/confbench/models``. A model is
found as ``<dir>/<filename>`` or ``<dir>/<name>/<filename>`` (so
``CONFBENCH_MODELS=../shared/models`` finds ``pydnet++/optimized_pydnet++.tflite``).
"""
from __future__ import annotations

import copy
import hashlib
import json
import os
import urllib.request
from pathlib import Path
from typing import Dict, List, Optional

from ..atomic import atomic_write_stream
from ..cachedir import cache_root
from ..errors import ConfigError, FormatError, UnknownNameError
from .sidecar import PACKAGE_MODELS_DIR  # models shipped inside the package (searched after the cache)

#: which provider type runs a model file, by suffix
MODEL_TYPES_BY_SUFFIX = {".onnx": "onnx", ".tflite": "tflite"}

_REGISTRY: Optional[Dict[str, dict]] = None


def _registry() -> Dict[str, dict]:
    global _REGISTRY
    if _REGISTRY is None:
        path = Path(__file__).resolve().parent / "registry.json"
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise FormatError(path, f"cannot read the models registry ({exc}); expected a JSON object with 'models'") from None
        _REGISTRY = {}
        for e in doc.get("models", []):
            _REGISTRY[e["name"]] = e
    return _REGISTRY


def registry_names() -> List[str]:
    return list(_registry())


def get_entry(name: str) -> dict:
    """The registry entry ``name`` (a copy); :class:`UnknownNameError` with suggestions otherwise."""
    reg = _registry()
    if name not in reg:
        raise UnknownNameError("relative-depth model", name, reg)
    return copy.deepcopy(reg[name])


def register_model(entry: dict, overwrite: bool = False) -> None:
    """Add an entry at run time (plug-ins, tests). Needs ``name``, ``type``, ``url``, ``filename``."""
    missing = [k for k in ("name", "type", "url", "filename") if k not in entry]
    if missing:
        raise ConfigError(f"model entry {entry!r} lacks {missing}")
    if entry["type"] not in MODEL_TYPES_BY_SUFFIX.values():
        raise ConfigError(f"model entry '{entry['name']}': type must be one of {sorted(set(MODEL_TYPES_BY_SUFFIX.values()))}")
    reg = _registry()
    if entry["name"] in reg and not overwrite:
        raise ConfigError(f"model '{entry['name']}' is already in the registry")
    e = dict(entry)
    e.setdefault("sha256", None)
    reg[e["name"]] = e


def unregister_model(name: str) -> None:
    _registry().pop(name, None)


def model_dirs(cache_dir=None) -> List[Path]:
    """Folders searched for models, in order (``cache_dir`` alone when given)."""
    if cache_dir is not None:
        return [Path(cache_dir).expanduser()]
    env = os.environ.get("CONFBENCH_MODELS")
    if env:
        return [Path(p).expanduser() for p in env.split(os.pathsep) if p]
    return [cache_root() / "models"]


def _find_local(entry: dict, cache_dir=None) -> Optional[Path]:
    for d in model_dirs(cache_dir) + [PACKAGE_MODELS_DIR]:
        for cand in (d / entry["filename"], d / entry["name"] / entry["filename"]):
            if cand.is_file():
                return cand
    return None


def where_found(path: Path) -> str:
    """Where a model file was found, without an absolute path (for run.json and tables)."""
    path = Path(path)
    if path.parent == PACKAGE_MODELS_DIR:
        return "bundled with confbench (confbench/models/)"
    return "in the local model cache"


def list_models(cache_dir=None) -> List[dict]:
    """All registry entries, each with ``local`` = the path found offline (or None), ``cached`` (bool)
    and ``provider`` (= ``type``)."""
    out = []
    for name in registry_names():
        e = get_entry(name)
        p = _find_local(e, cache_dir)
        e["local"] = str(p) if p else None
        e["cached"] = p is not None
        e["provider"] = e["type"]
        out.append(e)
    return out


def _sha256(path: Path) -> str:
    from ..checksum import sha256_file

    return sha256_file(path)


def fetch_model(name: str, cache_dir=None, sha256: Optional[str] = None, force: bool = False,
                url: Optional[str] = None, timeout: float = 60.0) -> Path:
    """Download the registry entry ``name`` into the model cache and return its path.

    The file is streamed into a temporary file next to its destination while
    its SHA-256 is computed; only when it matches the expected checksum
    (``sha256`` if given, else the entry's) is it renamed into place. On a
    mismatch the temporary file is removed and :class:`FormatError` names the
    URL, both checksums and the fix. An entry without a known checksum is
    refused unless ``sha256`` is given. An existing file with the right
    checksum is reused unless ``force``. ``url`` overrides the entry's URL
    (mirrors; ``file://`` URLs work).
    """
    entry = get_entry(name)
    if not (url or entry.get("url")):
        raise ConfigError(f"model '{name}' is not downloadable; create it locally: {entry.get('convert') or '(no recipe)'}")
    expected = (sha256 or entry.get("sha256") or "").lower() or None
    if sha256 and entry.get("sha256") and sha256.lower() != entry["sha256"].lower():
        raise ConfigError(f"model '{name}': the given sha256 {sha256} differs from the registry's {entry['sha256']}")
    if expected is None:
        raise ConfigError(f"model '{name}' has no verified sha256 in the registry, so confbench will not install it "
                          f"unverified; check the file's checksum from its source ({entry.get('homepage') or entry['url']}) "
                          f"and pass it: fetch_model('{name}', sha256=...) / confbench models fetch {name} --sha256 ...")
    dest_dir = model_dirs(cache_dir)[0]
    dest_dir.mkdir(parents=True, exist_ok=True)
    dest = dest_dir / entry["filename"]
    if dest.is_file() and not force:
        if _sha256(dest) == expected:
            return dest
    src = url or entry["url"]
    h = hashlib.sha256()

    def chunks():
        try:
            with urllib.request.urlopen(src, timeout=timeout) as resp:  # noqa: S310 (user-requested download)
                for block in iter(lambda: resp.read(1 << 20), b""):
                    h.update(block)
                    yield block
        except OSError as exc:  # URLError is an OSError
            raise ConfigError(f"model '{name}': download from {src} failed: {exc}") from None

    def verify():
        got = h.hexdigest()
        if got != expected:
            raise FormatError(src, f"sha256 of the downloaded file is {got}, expected {expected}; the partial file "
                                   f"was removed (a wrong or changed file, or a broken download: retry, or check the source)")

    atomic_write_stream(dest, chunks(), verify)
    return dest


def resolve_model(name_or_path, cache_dir=None) -> Path:
    """A model file path, offline: an existing file, or a registry entry found in the cache folders."""
    p = Path(str(name_or_path)).expanduser()
    if p.is_file():
        return p
    reg = _registry()
    name = str(name_or_path)
    if name in reg:
        found = _find_local(reg[name], cache_dir)
        if found is not None:
            return found
        dirs = ", ".join(str(d) for d in model_dirs(cache_dir))
        how = (f"create it once with `{reg[name]['convert']}`" if reg[name].get("convert") and not reg[name].get("url")
               else f"fetch it once with `confbench models fetch {name}` (or confbench.models.fetch_model('{name}'))")
        raise ConfigError(f"model '{name}' is not in the local model cache (looked for {reg[name]['filename']} in {dirs}); "
                          f"{how}, or point CONFBENCH_MODELS at a folder holding it")
    if p.suffix.lower() in MODEL_TYPES_BY_SUFFIX or os.sep in name or "/" in name:
        raise ConfigError(f"model file {p} does not exist")
    raise UnknownNameError("relative-depth model", name, reg)
