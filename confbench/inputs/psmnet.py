"""The ``psmnet`` input kind: PSMNet (Chang & Chen, CVPR 2018) run with onnxruntime.

The bundled graph ``confbench/models/psmnet.onnx`` is the authors' KITTI 2015 checkpoint
(MIT), exported by ``baselines/psmnet.py`` (provenance and sha256 in ``psmnet.json``). Per
frame it gives the left-view disparity and summaries of the network's softmax p(d) over the
192 disparities 0..191 px, as auxiliary maps (methods ask for ``"aux:<name>"``):

* ``psmnet_peak``: max_d p(d) (higher = more confident);
* ``psmnet_entropy``: -sum p ln p, nats (lower = more confident);
* ``psmnet_ratio``: p(second-highest mode) / p(highest mode), 0 = unimodal (lower = more confident);
* ``psmnet_std``: standard deviation of d under p, px (lower = more confident);
* ``psmnet_mad``: expected absolute deviation sum p |d - disparity|, px (lower = more confident).

On request (a method's need, or ``cost_volume=True``) it also gives ``cost_volume`` =
-log p(d), float32 (192, H, W), lower = better ([d, y, x] compares left (y, x) with right
(y, x - d), as :class:`confbench.frame.Inputs` defines). It is not cached (368 MB for a KITTI
frame): asking for it runs the network again (the disparity and aux maps it gives are cached).

Right view (``right_disparity``, ``right_cost_volume``): computed only when asked for
(``with_right=True`` or a method that needs it): the network runs again on the horizontally
flipped pair with the views swapped, and the result is flipped back (twice the time).

Pre-processing, as the reference KITTI script: RGB / 255, ImageNet mean/std, zero-padded
(after normalisation) at the top and right to a multiple of 16 and at least 256 px (the
network's 64x64 pyramid pool needs 256); every output is cropped back. Disparities <= 0 are
NaN (none in practice: the expectation of p is > 0).

Time and memory (``benchmarks/psmnet_speed.py``, measured on a shared 2-core machine): 32
CPU-seconds per 375x1242 KITTI frame (mostly the 3-D convolutions over the 1/4-resolution cost
volume), peak RSS 3.2 GB, both growing linearly with the pixel count; twice the time with the
right view. Every frame computed is logged (``logging``, INFO) with its time. The network's search range is fixed at 192 px: larger disparities cannot be
predicted.

Training caveat: the checkpoint was fine-tuned on KITTI 2015 training frames, so
``describe()`` says ``possibly_trained_on: ["kitti2015"]``.

Cache (with a ``cache_dir``): ``<cache_dir>/<name>/<dataset>/<frame_id>.pfm`` (+ ``_right.pfm``)
and ``<frame_id>_aux.npz`` next to the key file of :mod:`.cache`; the key holds the model's
sha256, the onnxruntime version, the providers and the images' fingerprints, so a changed model
or parameter recomputes.
"""
from __future__ import annotations

import io
import logging
import time
from pathlib import Path
from typing import Dict, Optional, Tuple

import numpy as np

from ..errors import ConfigError, FormatError, InputError
from ..frame import Frame
from .base import INPUTS, InputMaps, InputSource

log = logging.getLogger(__name__)

MODEL_PATH = Path(__file__).resolve().parents[1] / "models" / "psmnet.onnx"
#: the ONNX outputs turned into aux maps ``psmnet_<name>``
STATS = ("peak", "entropy", "ratio", "std", "mad")
AUX_NAMES = tuple(f"psmnet_{s}" for s in STATS)
MAXDISP = 192
MULTIPLE = 16
MIN_SIZE = 256
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
#: bumped when the pre-/post-processing here changes (invalidates caches)
PROCESSING_VERSION = 1

TRAINING_NOTE = ("PSMNet's released KITTI 2015 checkpoint was fine-tuned on KITTI 2015 training frames "
                 "(the reference loader takes 160 of the 200 in directory order, so any of them may have "
                 "been seen): its errors on KITTI 2015 training frames are optimistic")


def padded_size(h: int, w: int) -> Tuple[int, int]:
    """(H, W) of the network input for an h x w image: multiples of 16, at least 256."""
    def up(x):
        return max(MIN_SIZE, -(-int(x) // MULTIPLE) * MULTIPLE)
    return up(h), up(w)


def normalise(img: np.ndarray) -> np.ndarray:
    """uint8 (H, W, 3) RGB (or (H, W) gray, replicated) -> float32 (3, H, W): (x/255 - mean) / std."""
    img = np.asarray(img)
    if img.dtype != np.uint8:
        raise InputError(f"psmnet: images must be uint8, got {img.dtype}")
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] < 3:
        raise InputError(f"psmnet: images must be (H, W, 3) RGB or (H, W) gray, got shape {img.shape}")
    x = img[..., :3].astype(np.float32) / np.float32(255.0)
    x = (x - np.asarray(IMAGENET_MEAN, np.float32)) / np.asarray(IMAGENET_STD, np.float32)
    return np.ascontiguousarray(x.transpose(2, 0, 1))


def pad_for_psmnet(x: np.ndarray) -> Tuple[np.ndarray, int]:
    """Zero-pad a normalised (3, h, w) image at the top and right to :func:`padded_size`.

    Returns ``(padded (1, 3, H, W), top)``: crop a result back with ``[..., top:, :w]``."""
    _, h, w = x.shape
    H, W = padded_size(h, w)
    out = np.zeros((1, 3, H, W), np.float32)
    out[0, :, H - h:, :w] = x
    return out, H - h


def run_psmnet(session, left: np.ndarray, right: np.ndarray, with_cost_volume: bool = False) -> Dict[str, np.ndarray]:
    """One PSMNet pass on a uint8 RGB pair -> ``{"disparity", "peak", ..., ["cost_volume"]}`` cropped to (h, w).

    ``disparity`` and the stats are float32 (h, w); ``cost_volume`` = -log p(d), float32 (192, h, w),
    from the graph's ``logits`` output (p = softmax over d).
    """
    left, right = np.asarray(left), np.asarray(right)
    if left.shape != right.shape:
        raise InputError(f"psmnet: left image {left.shape} and right image {right.shape} differ in shape")
    h, w = left.shape[:2]
    L, top = pad_for_psmnet(normalise(left))
    R, _ = pad_for_psmnet(normalise(right))
    names = ["disparity", *STATS] + (["logits"] if with_cost_volume else [])
    outs = session.run(names, {"left": L, "right": R})
    res = {}
    for n, a in zip(names, outs):
        res[n] = np.ascontiguousarray(a[0][..., top:, :w], dtype=np.float32)
    if with_cost_volume:
        res["cost_volume"] = neg_log_softmax(res.pop("logits"))
    return res


def neg_log_softmax(logits: np.ndarray) -> np.ndarray:
    """-log softmax over axis 0 of a (D, H, W) float32 volume, in place of ``logits`` (float32 out)."""
    m = logits.max(axis=0)
    logits -= m  # z <= 0
    lse = np.log(np.exp(logits).sum(axis=0, dtype=np.float32))
    logits -= lse
    np.negative(logits, out=logits)
    return logits


def _flip(res: Dict[str, np.ndarray]) -> Dict[str, np.ndarray]:
    return {k: np.ascontiguousarray(v[..., ::-1]) for k, v in res.items()}


class PSMNetSource(InputSource):
    """PSMNet as an input source (see the module docstring).

    Parameters: ``model`` (ONNX path; default the bundled ``psmnet.onnx``), ``threads``
    (onnxruntime intra-op threads, 0 = all cores), ``providers`` (``cpu``, ``cuda``, ...),
    ``with_right`` (None = when a method needs it, True = always, False = never),
    ``cost_volume`` (None = when a method needs it, True = always, False = never).
    """

    kind = "psmnet"

    def __init__(self, name: Optional[str] = None, *, model=None, threads: int = 0, providers=None,
                 with_right: Optional[bool] = None, cost_volume: Optional[bool] = None):
        self.name = name or "psmnet"
        self.model = Path(model) if model is not None else MODEL_PATH
        if not self.model.is_file():
            raise ConfigError(f"input '{self.name}': PSMNet ONNX model {self.model} not found "
                              f"(export it with python -m baselines.psmnet --checkpoint ...)")
        try:
            self.threads = int(threads)
        except (TypeError, ValueError):
            raise ConfigError(f"input '{self.name}': threads must be an integer, got {threads!r}") from None
        for k, v in (("with_right", with_right), ("cost_volume", cost_volume)):
            if v is not None and not isinstance(v, bool):
                raise ConfigError(f"input '{self.name}': {k} must be true, false or unset, got {v!r}")
        self.providers = providers
        self.with_right, self.with_cost_volume = with_right, cost_volume

    # -- model ---------------------------------------------------------------------------
    def session(self):
        from ..models.sessions import get_session

        return get_session(self.model, threads=self.threads, providers=self.providers,
                           what="PSMNet ONNX model")

    def model_sha256(self) -> str:
        from ..checksum import sha256_file

        return sha256_file(self.model)

    def _wants(self, needs) -> Tuple[bool, bool]:
        """(right view, cost volumes) to compute for this call's ``needs``."""
        needs = set(needs or ())
        right = self.with_right if self.with_right is not None else bool(
            needs & {"right_disparity", "right_cost_volume"})
        cv = self.with_cost_volume if self.with_cost_volume is not None else bool(
            needs & {"cost_volume", "right_cost_volume"})
        return right, cv

    # -- compute -------------------------------------------------------------------------
    def compute(self, frame: Frame, with_right: bool = False, cost_volume: bool = False) -> InputMaps:
        """Run the network on ``frame`` (twice with ``with_right``); no cache."""
        left, right = frame.load_left(), frame.load_right()
        sess = self.session()
        t0 = time.perf_counter()
        res = run_psmnet(sess, left, right, with_cost_volume=cost_volume)
        res_r = None
        if with_right:
            res_r = _flip(run_psmnet(sess, np.ascontiguousarray(right[:, ::-1]),
                                     np.ascontiguousarray(left[:, ::-1]), with_cost_volume=cost_volume))
        log.info("psmnet: %s/%s %dx%d in %.1f s%s", frame.dataset, frame.frame_id, left.shape[0], left.shape[1],
                 time.perf_counter() - t0, " (left and right views)" if with_right else "")
        return self._maps(res, res_r)

    @staticmethod
    def _disp(d: np.ndarray) -> np.ndarray:
        d = np.array(d, dtype=np.float32)
        d[~(d > 0)] = np.nan
        return d

    def _maps(self, res, res_r) -> InputMaps:
        aux = {f"psmnet_{s}": res[s] for s in STATS}
        cv = res.get("cost_volume")
        rcv = None if res_r is None else res_r.get("cost_volume")
        return InputMaps(disparity=self._disp(res["disparity"]),
                         right_disparity=None if res_r is None else self._disp(res_r["disparity"]),
                         cost_volume=cv, right_cost_volume=rcv, aux=aux)

    # -- cache ---------------------------------------------------------------------------
    def cache_key(self, frame: Frame) -> dict:
        """Everything the cached maps depend on (compared verbatim with the stored key)."""
        import onnxruntime

        from ..identity import file_identity

        return {"kind": self.kind, "model_sha256": self.model_sha256(), "onnxruntime": onnxruntime.__version__,
                "providers": str(self.providers or "cpu"), "processing": PROCESSING_VERSION,
                "left": file_identity(frame.left_path), "right": file_identity(frame.right_path)}

    @staticmethod
    def aux_path(cache_dir, source_name: str, frame: Frame) -> Path:
        from .cache import cache_paths

        p = Path(cache_paths(cache_dir, source_name, frame)["disparity"])
        return p.with_name(p.name[:-len(".pfm")] + "_aux.npz")

    def _load_aux(self, path: Path, shape) -> Optional[Dict[str, np.ndarray]]:
        try:
            with np.load(path) as z:
                aux = {k: np.asarray(z[k], np.float32) for k in AUX_NAMES}
        except (OSError, ValueError, KeyError):
            return None
        return aux if all(a.shape == tuple(shape) for a in aux.values()) else None

    def provide(self, frame: Frame, cache_dir: Optional[Path] = None, needs=None) -> InputMaps:
        """The frame's maps; ``needs`` (the methods' need names) decides right view / cost volume."""
        want_right, want_cv = self._wants(needs)
        if cache_dir is None:
            return self.compute(frame, with_right=want_right, cost_volume=want_cv)
        from ..io import atomic_write_bytes
        from .cache import cache_paths, load_cached, store_cached

        key = self.cache_key(frame)
        auxp = self.aux_path(cache_dir, self.name, frame)
        if not want_cv:  # cost volumes are not cached: asking for them always runs the network
            maps = load_cached(cache_dir, self.name, frame, key, with_right=want_right, with_stack=False)
            if maps is not None:
                aux = self._load_aux(auxp, maps.disparity.shape)
                if aux is not None:
                    maps.aux.update(aux)
                    maps.files["aux"] = str(auxp)
                    return maps
        maps = self.compute(frame, with_right=want_right, cost_volume=want_cv)
        keyp = Path(cache_paths(cache_dir, self.name, frame)["key"])
        if keyp.exists():
            keyp.unlink()  # the old key must not vouch for the new aux file
        buf = io.BytesIO()
        np.savez(buf, **maps.aux)
        atomic_write_bytes(auxp, buf.getvalue())
        store_cached(cache_dir, self.name, frame, key, maps)
        maps.files["aux"] = str(auxp)
        return maps

    def describe(self) -> dict:
        side = {}
        try:
            from ..models.sidecar import read_sidecar

            side = read_sidecar(self.model)
        except FormatError as exc:
            side = {"sidecar_error": str(exc)}
        return {"name": self.name, "type": self.kind,
                "params": {"threads": self.threads, "providers": self.providers, "with_right": self.with_right,
                           "cost_volume": self.with_cost_volume},
                "model": self.model.name, "model_sha256": self.model_sha256(),
                "weights": side.get("weights"), "licence": side.get("licence"),
                "aux": list(AUX_NAMES), "maxdisp": MAXDISP,
                "preprocessing": "RGB/255, ImageNet mean/std, zero-padded top/right to a multiple of 16 "
                                 "(>= 256), cropped back",
                "possibly_trained_on": ["kitti2015"], "training_note": TRAINING_NOTE}


def _make(name=None, **params):
    """Build the 'psmnet' input source (see PSMNetSource)."""
    return PSMNetSource(name, **params)


INPUTS.register("psmnet", _make, description="PSMNet (KITTI 2015 checkpoint) via onnxruntime, "
                                             "with softmax-confidence aux maps")
