"""``confbench predict``: run a user's ONNX stereo network over a dataset, write disparity maps.

The maps land in the input layout the ``files`` source reads back:
``<out_dir>/<frame_id>.pfm`` (or ``.npy`` / KITTI ``.png``), written
atomically; frames whose file already exists are skipped (resumable).
``<out_dir>/predict.json`` records the model (path, size, sha256) and every
setting used.

Tensor conventions are read from the ONNX session (input names, ranks,
static or dynamic sizes) and checked against the chosen preset:

``generic`` (default)
    two image inputs (N x 3 x H x W; the one whose name contains ``right``
    is the right image, else the second) or one stacked input (N x 6 x H x W,
    left then right channels). RGB, 0-255 floats, dynamic sizes padded to a
    multiple of 32.
``crestereo``
    inputs ``left``, ``right`` (1 x 3 x H x W) [+ ``flow_init``
    1 x 2 x H/2 x W/2], or the combined export ``init_left``, ``init_right``
    (half size), ``next_left``, ``next_right``; output N x 2 x H x W,
    disparity = channel 0. BGR 0-255. Fixed-size exports: images are
    *resized* to the model size (bilinear) and the disparity is resized back
    and multiplied by ``original_width / model_width``. Combined exports get
    the half-size pass's images resized to half the model size. For a
    ``flow_init`` export the half-size pass needs the matching no-flow model
    (``init_model=``); without it ``flow_init`` is zeros (a single pass,
    documented in predict.json).
``igev``
    the community export: one input ``images`` 1 x 6 x H x W (left RGB then
    right RGB, 0-255), output ``disparity`` 1 x 1 x H x W; sizes padded to a
    multiple of 32 (fixed-size exports: padded to the model size when the
    image fits, else resized).

Geometry rules: padding replicates edge pixels and splits evenly (left =
pad // 2, right = the rest; same vertically, as IGEV's ``InputPadder``);
the disparity is cropped back, which needs no rescaling. Resizing multiplies
the disparity by ``original_width / model_width``. An output at another
resolution than the network input (e.g. 1/4) is first resized to the input
size and multiplied by ``input_width / output_width``. ``output_scale``
multiplies the raw output (e.g. ``-1`` for RAFT-style negative
disparities); a result that is mostly negative raises
:class:`~confbench.errors.InputError` suggesting it.

Normalisation (``normalize``): ``"none"`` (0-255 floats), ``"unit"``
(x / 255), ``"imagenet"`` ((x / 255 - mean) / std with the ImageNet RGB
mean/std, permuted for BGR), ``"signed"`` (x / 127.5 - 1).
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from ..errors import ConfigError, InputError
from ..frame import Frame

NORMALIZATIONS = ("none", "unit", "imagenet", "signed")
IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], np.float32)
OUT_FORMATS = {"pfm": ".pfm", "npy": ".npy", "png": ".png", "kitti": ".png"}

PRESETS: Dict[str, dict] = {
    "generic": dict(layouts=("pair", "stacked"), channel_order="rgb", normalize="none",
                    pad_multiple=32, fit="pad", output_channel=0, output_scale=1.0, output_names=()),
    "crestereo": dict(layouts=("pair", "pair_flow", "combined"), channel_order="bgr", normalize="none",
                      pad_multiple=32, fit="resize", output_channel=0, output_scale=1.0,
                      output_names=("next_output", "output")),
    "igev": dict(layouts=("stacked",), channel_order="rgb", normalize="none", pad_multiple=32,
                 fit="pad", output_channel=0, output_scale=1.0, output_names=("disparity",)),
}

_LAYOUT_TEXT = {"pair": "two image inputs N x 3 x H x W (left, right)",
                "pair_flow": "inputs left, right (N x 3 x H x W) and flow_init (N x 2 x H/2 x W/2)",
                "combined": "inputs init_left, init_right, next_left, next_right",
                "stacked": "one input N x 6 x H x W (left and right stacked on channels)"}


@dataclass
class _Tensor:
    name: str
    shape: Tuple
    type: str

    @property
    def channels(self) -> Optional[int]:
        return self.shape[1] if len(self.shape) == 4 and isinstance(self.shape[1], int) else None

    @property
    def hw(self) -> Optional[Tuple[int, int]]:
        """Static (H, W) or None when either is dynamic."""
        if len(self.shape) != 4:
            return None
        h, w = self.shape[2], self.shape[3]
        return (h, w) if isinstance(h, int) and isinstance(w, int) and h > 0 and w > 0 else None

    @property
    def dtype(self):
        return np.float16 if self.type == "tensor(float16)" else np.float32


def _describe_inputs(tensors: Sequence[_Tensor]) -> str:
    return ", ".join(f"{t.name} {'x'.join(str(s) for s in t.shape)} {t.type}" for t in tensors)


from ..checksum import sha256_file  # noqa: E402


def _session(model_path, providers=None, threads=None):
    from ..models.sessions import get_session

    if not Path(model_path).is_file():
        raise ConfigError(f"ONNX model {model_path} not found")
    return get_session(model_path, threads or 0, providers, what="ONNX stereo model")


def _tensors(nodes) -> List[_Tensor]:
    out = []
    for n in nodes:
        shape = tuple(s if isinstance(s, int) else None for s in (n.shape or ()))
        out.append(_Tensor(n.name, shape, n.type))
    return out


class StereoNet:
    """An ONNX stereo network with a preset's tensor conventions.

    ``predict(left, right) -> float32 (H, W)`` takes uint8 (H, W, 3) RGB
    images and returns the disparity in pixels of the input resolution
    (values <= 0 are left as they are; writers mark them invalid).
    Parameters left as None take the preset's value (module docstring).
    """

    def __init__(self, model_path, preset: str = "generic", *, input_size: Optional[Tuple[int, int]] = None,
                 pad_multiple: Optional[int] = None, normalize: Optional[str] = None,
                 channel_order: Optional[str] = None, output_channel: Optional[int] = None,
                 output_scale: Optional[float] = None, fit: Optional[str] = None, init_model=None,
                 providers=None, threads=None):
        if preset not in PRESETS:
            from ..errors import UnknownNameError
            raise UnknownNameError("stereo ONNX preset", preset, PRESETS)
        cfg = dict(PRESETS[preset])
        for k, v in dict(pad_multiple=pad_multiple, normalize=normalize, channel_order=channel_order,
                         output_channel=output_channel, output_scale=output_scale, fit=fit).items():
            if v is not None:
                cfg[k] = v
        if cfg["normalize"] not in NORMALIZATIONS:
            raise ConfigError(f"normalize must be one of {NORMALIZATIONS}, got {cfg['normalize']!r}")
        if cfg["channel_order"] not in ("rgb", "bgr"):
            raise ConfigError(f"channel_order must be 'rgb' or 'bgr', got {cfg['channel_order']!r}")
        if cfg["fit"] not in ("pad", "resize"):
            raise ConfigError(f"fit must be 'pad' or 'resize', got {cfg['fit']!r}")
        if cfg["pad_multiple"] is not None and int(cfg["pad_multiple"]) < 1:
            raise ConfigError(f"pad_multiple must be >= 1, got {cfg['pad_multiple']}")
        if input_size is not None:
            input_size = tuple(int(v) for v in input_size)
            if len(input_size) != 2 or min(input_size) < 1:
                raise ConfigError(f"input_size must be (height, width), got {input_size}")
        self.model_path, self.preset, self.cfg, self.input_size = Path(model_path), preset, cfg, input_size
        self.session = _session(model_path, providers, threads)
        self.inputs = _tensors(self.session.get_inputs())
        self.outputs = _tensors(self.session.get_outputs())
        self.layout, self.feed_names = self._detect_layout()
        self.init_session = self.init_net = None
        if init_model is not None:
            if self.layout != "pair_flow":
                raise ConfigError(f"init_model is only used with a flow_init model; {self.model_path} has "
                                  f"{_describe_inputs(self.inputs)}")
            self.init_net = StereoNet(init_model, preset, channel_order=cfg["channel_order"],
                                      normalize=cfg["normalize"], output_channel=None,
                                      providers=providers, threads=threads)
            if self.init_net.layout != "pair":
                raise ConfigError(f"init_model {init_model} must take two images (no flow_init), has "
                                  f"{_describe_inputs(self.init_net.inputs)}")
            self.init_session = self.init_net.session
        self.output_name = self._pick_output()

    # ------------------------------------------------------------- introspection
    def _detect_layout(self):
        names = [t.name for t in self.inputs]
        lower = {n.lower(): n for n in names}
        bad = [t for t in self.inputs if t.type not in ("tensor(float)", "tensor(float16)")]
        if bad:
            raise ConfigError(f"{self.model_path}: inputs must be float tensors, got {_describe_inputs(bad)}")
        wrong_rank = [t for t in self.inputs if len(t.shape) != 4]
        if wrong_rank:
            raise ConfigError(f"{self.model_path}: expected N x C x H x W inputs, got {_describe_inputs(self.inputs)}")
        layout, feed = None, {}
        if {"init_left", "init_right", "next_left", "next_right"} <= set(lower) and len(names) == 4:
            layout = "combined"
            feed = {k: lower[k] for k in ("init_left", "init_right", "next_left", "next_right")}
        elif len(names) == 3 and any(t.channels == 2 or "flow" in t.name.lower() for t in self.inputs):
            flow = next(t for t in self.inputs if t.channels == 2 or "flow" in t.name.lower())
            imgs = [t for t in self.inputs if t is not flow]
            if all(t.channels in (3, None) for t in imgs):
                layout = "pair_flow"
                left, right = self._order_pair(imgs)
                feed = {"left": left, "right": right, "flow_init": flow.name}
        elif len(names) == 2 and all(t.channels in (3, None) for t in self.inputs):
            layout = "pair"
            left, right = self._order_pair(self.inputs)
            feed = {"left": left, "right": right}
        elif len(names) == 1 and self.inputs[0].channels in (6, None):
            layout = "stacked"
            feed = {"images": names[0]}
        allowed = self.cfg["layouts"]
        if layout is None or layout not in allowed:
            expected = "; or ".join(_LAYOUT_TEXT[a] for a in allowed)
            raise ConfigError(f"{self.model_path}: its inputs ({_describe_inputs(self.inputs)}) do not match preset "
                              f"'{self.preset}', which expects {expected}")
        return layout, feed

    @staticmethod
    def _order_pair(tensors):
        a, b = tensors
        if "right" in a.name.lower() and "right" not in b.name.lower():
            return b.name, a.name
        return a.name, b.name

    def _pick_output(self) -> str:
        names = [t.name for t in self.outputs]
        for n in self.cfg["output_names"]:
            if n in names:
                return n
        return names[0]

    def _tensor(self, name) -> _Tensor:
        return next(t for t in self.inputs if t.name == name)

    # ------------------------------------------------------------- geometry
    def plan(self, height: int, width: int) -> dict:
        """How an (H, W) pair is fed: ``{"mode": "pad"|"resize"|"native", "size": (h, w), "pad": (t, b, l, r)}``."""
        main = self._tensor(self.feed_names.get("next_left") or self.feed_names.get("left")
                            or self.feed_names["images"])
        static = main.hw
        if static is not None and self.input_size is not None and tuple(self.input_size) != static:
            raise ConfigError(f"{self.model_path} has a fixed input size {static[0]}x{static[1]}; "
                              f"input_size {self.input_size} cannot be used")
        target = static or self.input_size
        m = int(self.cfg["pad_multiple"] or 1)
        if target is None:
            if self.layout in ("combined", "pair_flow"):
                m = _lcm(m, 2)  # the half-size pass needs even sizes
            th, tw = int(math.ceil(height / m) * m), int(math.ceil(width / m) * m)
            mode = "pad" if (th, tw) != (height, width) else "native"
        else:
            th, tw = target
            fits = th >= height and tw >= width
            if (th, tw) == (height, width):
                mode = "native"
            elif static is not None and self.cfg["fit"] == "pad" and fits:
                mode = "pad"
            else:
                mode = "resize"
        pad = (0, 0, 0, 0)
        if mode == "pad":
            ph, pw = th - height, tw - width
            pad = (ph // 2, ph - ph // 2, pw // 2, pw - pw // 2)
        return {"mode": mode, "size": (int(th), int(tw)), "pad": pad}

    def _to_tensor(self, img: np.ndarray, dtype) -> np.ndarray:
        x = img.astype(np.float32)
        mean, std = IMAGENET_MEAN, IMAGENET_STD
        if self.cfg["channel_order"] == "bgr":
            x = x[..., ::-1]
            mean, std = mean[::-1], std[::-1]
        norm = self.cfg["normalize"]
        if norm == "unit":
            x = x / 255.0
        elif norm == "imagenet":
            x = (x / 255.0 - mean) / std
        elif norm == "signed":
            x = x / 127.5 - 1.0
        return np.ascontiguousarray(x.transpose(2, 0, 1)[None]).astype(dtype)

    def _geometry(self, img: np.ndarray, plan: dict) -> np.ndarray:
        th, tw = plan["size"]
        if plan["mode"] == "pad":
            t, b, l, r = plan["pad"]
            return cv2.copyMakeBorder(img, t, b, l, r, cv2.BORDER_REPLICATE)
        if plan["mode"] == "resize":
            return cv2.resize(img, (tw, th), interpolation=cv2.INTER_LINEAR)
        return img

    def _disparity_from(self, out: np.ndarray, size: Tuple[int, int]) -> np.ndarray:
        """Raw output -> (h, w) float32 at the network input ``size``, in input-size pixels."""
        a = np.asarray(out, dtype=np.float32)
        if a.ndim == 4:  # N x C x H x W: batch 0
            a = a[0]
        if a.ndim == 3:  # C x H x W (or a batch of one H x W)
            ch = int(self.cfg["output_channel"] or 0)
            if not 0 <= ch < a.shape[0]:
                raise InputError(f"{self.model_path}: output '{self.output_name}' has shape {out.shape}; "
                                 f"output_channel {ch} does not exist")
            a = a[ch]
        if a.ndim != 2:
            raise InputError(f"{self.model_path}: output '{self.output_name}' has shape {out.shape}, "
                             f"expected N x C x H x W, N x H x W or H x W")
        h, w = size
        if a.shape != (h, w):
            a = cv2.resize(a, (w, h), interpolation=cv2.INTER_LINEAR) * np.float32(w / a.shape[1])
        return a

    def _run(self, session, feeds) -> np.ndarray:
        try:
            return session.run([self.output_name] if session is self.session else None, feeds)[0]
        except Exception as exc:
            shapes = {k: v.shape for k, v in feeds.items()}
            raise InputError(f"{self.model_path}: inference failed for inputs {shapes} "
                             f"({type(exc).__name__}: {str(exc)[:300]})") from None

    def predict(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """Disparity (float32 (H, W), pixels of the input images) for one RGB uint8 pair."""
        if left.shape != right.shape or left.ndim != 3 or left.shape[2] != 3:
            raise InputError(f"left {left.shape} and right {right.shape} images must be equal (H, W, 3) arrays")
        H, W = left.shape[:2]
        plan = self.plan(H, W)
        th, tw = plan["size"]
        L, R = self._geometry(left, plan), self._geometry(right, plan)
        f = self.feed_names
        dtype = self._tensor(next(iter(f.values()))).dtype
        if self.layout == "stacked":
            feeds = {f["images"]: np.concatenate([self._to_tensor(L, dtype), self._to_tensor(R, dtype)], axis=1)}
        else:
            key_l, key_r = ("next_left", "next_right") if self.layout == "combined" else ("left", "right")
            feeds = {f[key_l]: self._to_tensor(L, dtype), f[key_r]: self._to_tensor(R, dtype)}
        if self.layout in ("combined", "pair_flow"):
            hh, hw = th // 2, tw // 2
            Lh = cv2.resize(L, (hw, hh), interpolation=cv2.INTER_LINEAR)
            Rh = cv2.resize(R, (hw, hh), interpolation=cv2.INTER_LINEAR)
            if self.layout == "combined":
                feeds[f["init_left"]] = self._to_tensor(Lh, dtype)
                feeds[f["init_right"]] = self._to_tensor(Rh, dtype)
            else:
                ft = self._tensor(f["flow_init"])
                fh, fw = ft.hw or (hh, hw)
                if self.init_session is not None:
                    init_out = self.init_net._run(self.init_session, {
                        self.init_net.feed_names["left"]: self._to_tensor(Lh, dtype),
                        self.init_net.feed_names["right"]: self._to_tensor(Rh, dtype)})
                    flow = np.asarray(init_out, np.float32)
                    if flow.ndim != 4 or flow.shape[1] != 2:
                        raise InputError(f"init_model output has shape {flow.shape}, expected N x 2 x H x W")
                    if flow.shape[2:] != (fh, fw):
                        flow = np.stack([cv2.resize(c, (fw, fh), interpolation=cv2.INTER_LINEAR)
                                         for c in flow[0]])[None] * np.float32(fw / flow.shape[3])
                else:
                    flow = np.zeros((1, 2, fh, fw), np.float32)
                feeds[f["flow_init"]] = flow.astype(ft.dtype)
        raw = self._run(self.session, feeds)
        d = self._disparity_from(raw, (th, tw)) * np.float32(self.cfg["output_scale"])
        if plan["mode"] == "pad":
            t, b, l, r = plan["pad"]
            d = d[t:th - b, l:tw - r]
        elif plan["mode"] == "resize":
            d = cv2.resize(d, (W, H), interpolation=cv2.INTER_LINEAR) * np.float32(W / tw)
        return np.ascontiguousarray(d, dtype=np.float32)

    def describe(self) -> dict:
        return {"model": str(self.model_path), "preset": self.preset, "layout": self.layout,
                "inputs": _describe_inputs(self.inputs), "output": self.output_name,
                "input_size": self.input_size, **{k: v for k, v in self.cfg.items() if k != "layouts"},
                "flow_init": (None if self.layout != "pair_flow" else
                              ("init_model" if self.init_session is not None else "zeros"))}


def _lcm(a: int, b: int) -> int:
    return a * b // math.gcd(a, b)


def _check_sign(d: np.ndarray, frame_id: str, model) -> None:
    fin = np.isfinite(d) & (d != 0)
    if fin.any() and (d[fin] < 0).mean() > 0.5:
        raise InputError(f"{model}: the prediction for frame {frame_id} is mostly negative "
                         f"({(d[fin] < 0).mean():.0%} of pixels; a RAFT-style flow-x output?); "
                         f"pass output_scale=-1 (--output-scale -1)")


#: where maps go: flat ``<out>/<frame_id>.<fmt>``; the KITTI submission ``<out>/disp_0/<frame_id>.png``
#: (uint16 x 256, 0 = invalid); the MiddEval3 submission ``<out>/training<res>/<Scene>/disp0<NAME>.pfm``
#: with ``time<NAME>.txt`` (the network's seconds for the frame) beside it
LAYOUTS = ("flat", "kitti", "middlebury")


def layout_format(layout: str, fmt: str) -> str:
    """The file format a layout writes: the submission layouts fix it (KITTI PNG, MiddEval3 PFM)."""
    return {"kitti": "kitti", "middlebury": "pfm"}.get(layout, fmt)


def output_path(out_dir, frame: Frame, fmt: str = "pfm", layout: str = "flat", name: str = "CB") -> Path:
    """Where ``frame``'s map goes under ``out_dir`` in ``layout`` (frame ids with '/' become sub-folders)."""
    if fmt not in OUT_FORMATS:
        raise ConfigError(f"output format must be one of {sorted(OUT_FORMATS)}, got {fmt!r}")
    if layout == "kitti":
        return Path(out_dir) / "disp_0" / f"{frame.frame_id}.png"
    if layout == "middlebury":
        meta = frame.meta if isinstance(frame.meta, dict) else {}
        if not meta.get("resolution") or not meta.get("scene"):
            raise ConfigError(f"--layout middlebury needs MiddEval3 frames (dataset middlebury); frame "
                              f"{frame.frame_id} of {frame.dataset} has no resolution / scene")
        if not str(name).isalnum():
            raise ConfigError(f"--result-name {name!r}: MiddEval3 names are letters and digits only")
        return Path(out_dir) / f"training{meta['resolution']}" / meta["scene"] / f"disp0{name}.pfm"
    if layout != "flat":
        raise ConfigError(f"--layout {layout!r}: one of {', '.join(LAYOUTS)}")
    return Path(out_dir) / (frame.frame_id + OUT_FORMATS[fmt])


def predict_dataset(model_path, frames: Sequence[Frame], out_dir, *, preset: str = "generic",
                    input_size=None, pad_multiple=None, normalize=None, channel_order=None,
                    output_channel=None, output_scale=None, fit=None, init_model=None, fmt: str = "pfm",
                    providers=None, threads=None, progress: bool = True, overwrite: bool = False,
                    layout: str = "flat", name: str = "CB") -> List[Path]:
    """Run an ONNX stereo network on every frame and write ``<out_dir>/<frame_id>.<fmt>``.

    Returns the output path of every frame (in ``frames`` order), including
    frames skipped because their file already existed (``overwrite`` redoes
    them). Settings left as None take the preset's values (module docstring).
    Maps are float32 disparity in pixels of the frame's resolution; values
    <= 0 are stored as invalid (PFM: +inf, npy: NaN, PNG: 0).
    """
    from ..io import atomic_write_bytes, write_disparity

    frames = list(frames)
    out_dir = Path(out_dir)
    fmt = layout_format(layout, fmt)
    paths = [output_path(out_dir, fr, fmt, layout, name) for fr in frames]
    todo = [(fr, p) for fr, p in zip(frames, paths) if overwrite or not p.exists()]
    if not todo:
        return paths
    net = StereoNet(model_path, preset, input_size=input_size, pad_multiple=pad_multiple, normalize=normalize,
                    channel_order=channel_order, output_channel=output_channel, output_scale=output_scale,
                    fit=fit, init_model=init_model, providers=providers, threads=threads)
    record = {"model": str(Path(model_path).resolve()), "model_bytes": Path(model_path).stat().st_size,
              "model_sha256": sha256_file(model_path), "format": fmt, "output_layout": layout, **net.describe()}
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out_dir / "predict.json", json.dumps(record, indent=1, default=str).encode("utf-8"))
    it = todo
    if progress:
        from tqdm import tqdm
        it = tqdm(todo, desc=f"predict {Path(model_path).name}", unit="frame", disable=None)
    for fr, p in it:
        left, right = fr.load_left(), fr.load_right()
        t0 = time.perf_counter()
        d = net.predict(left, right)
        seconds = time.perf_counter() - t0
        _check_sign(d, fr.frame_id, model_path)
        p.parent.mkdir(parents=True, exist_ok=True)
        write_disparity(p, d)      # by suffix: .png = KITTI uint16 x 256, .pfm = +inf invalid
        if layout == "middlebury":
            atomic_write_bytes(p.parent / f"time{name}.txt", f"{seconds:.6f}\n".encode())
    return paths


# ----------------------------------------------------------------------------- CLI glue
