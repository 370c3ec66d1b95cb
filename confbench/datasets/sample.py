"""The bundled default dataset ``sample``: one real Middlebury scene plus three rendered scenes.

Frames (ids sorted): ``boxes``, ``motorcycle``, ``planes``, ``sphere``.

* ``motorcycle``: the Middlebury 2014 *Motorcycle* scene as shipped with
  scikit-image (``skimage.data.stereo_motorcycle()``, 500 x 741, a quarter of
  the full resolution): left/right RGB and the left GT disparity in pixels,
  whose unknown pixels scikit-image encodes as ``+inf`` (7.3 % of the
  pixels; its docstring says NaN). No occlusion mask is shipped, so only the
  implicit ``"all"`` mask exists. Cite Scharstein et al., GCPR 2014.
* ``planes`` (slanted planar boards over a ground plane), ``sphere`` (a
  sphere, a vertical cylinder and a ball), ``boxes`` (fronto-parallel boxes):
  procedural scenes ray-cast by :func:`render_scene` into a rectified stereo
  pair with *exact* GT disparity and a ``"noc"`` mask (pixels visible in both
  views). Surfaces carry a smooth random solid texture (sum of 3-D sinusoids
  in world coordinates, so both views see the same texture on a surface
  point) with Lambertian shading, 2 x 2 supersampling and a little sensor
  noise, so block matchers (SGBM) find matches. Everything is deterministic
  in ``(kind, seed, shape)``.

Files are generated once into ``$CONFBENCH_CACHE/sample-v1`` (default
``~/.cache/confbench/sample-v1``) or into ``root`` when given (created if
missing): ``<frame>/left.png``, ``right.png`` (RGB PNG), ``disp0GT.pfm``
(float32 PFM, +inf = unknown), ``noc.png`` (255 = visible in both views, 0
= occluded) and ``meta.json``. Each frame folder is built in a temporary
folder and renamed into place, so a crash or a concurrent run never leaves a
half-written frame. Frames reference these files (picklable, paths-based).

Splits: ``None`` / ``"all"`` (4 frames), ``"real"`` (motorcycle),
``"generated"`` (the three rendered scenes).
"""
from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import zlib
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

from ..cachedir import cache_root
from ..errors import ConfigError, DatasetError
from ..frame import DispFile, Frame, MaskFile
from .base import DatasetAdapter, register_dataset

VERSION = 1
FOLDER = f"sample-v{VERSION}"
#: the rendered scenes of the dataset: kind -> (seed, (H, W))
GENERATED = {"planes": (1, (288, 384)), "sphere": (2, (320, 416)), "boxes": (3, (256, 352))}
KINDS = ("planes", "sphere", "boxes")
SPLITS = {None: ("boxes", "motorcycle", "planes", "sphere"), "all": ("boxes", "motorcycle", "planes", "sphere"),
          "real": ("motorcycle",), "generated": ("boxes", "planes", "sphere")}

# camera: focal = FOCAL * W px; baseline chosen so that depth 2.5 has disparity NEAR_DISP * W
FOCAL = 0.8
NEAR_DISP = 0.15
BASELINE = NEAR_DISP * 2.5 / FOCAL
SUPERSAMPLE = 2
SENSOR_NOISE = 1.0  # grey levels, independent per view
LIGHT = np.array([-0.35, -0.7, -0.6]) / np.linalg.norm([-0.35, -0.7, -0.6])  # towards the light (up, left, front)


# --------------------------------------------------------------------------- geometry
# Every primitive has ``t(o, D) -> (N,)`` (ray parameter of the nearest hit, inf on a miss) and
# ``normal(o, P) -> (N, 3)`` (unit normal at hit points P, facing the camera at o). Ray directions
# have D_z = 1, so t is the depth Z of the hit point.

class _Plane:
    def __init__(self, p0, n, bounds=None):
        self.p0, self.n = np.asarray(p0, float), np.asarray(n, float) / np.linalg.norm(n)
        self.bounds = bounds

    def t(self, o, D):
        denom = D @ self.n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((self.p0 - o) @ self.n) / denom
        ok = (np.abs(denom) > 1e-12) & (t > 1e-6)
        if self.bounds is not None:
            c, u, v, hu, hv = self.bounds
            q = o + np.where(ok, t, 0)[:, None] * D - c
            ok &= (np.abs(q @ u) <= hu) & (np.abs(q @ v) <= hv)
        return np.where(ok, t, np.inf)

    def normal(self, o, P):
        n = self.n if (o - self.p0) @ self.n > 0 else -self.n
        return np.broadcast_to(n, P.shape)


def _board(center, normal, half_u, half_v, roll=0.0):
    """A finite planar rectangle centred at ``center``."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    u = np.cross([0.0, 1.0, 0.0], n)
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    c, s = math.cos(roll), math.sin(roll)
    u, v = c * u + s * v, -s * u + c * v
    return _Plane(center, n, (np.asarray(center, float), u, v, half_u, half_v))


class _Sphere:
    def __init__(self, c, r):
        self.c, self.r = np.asarray(c, float), float(r)

    def t(self, o, D):
        oc = o - self.c
        a = np.einsum("ij,ij->i", D, D)
        b = D @ oc
        disc = b * b - a * (oc @ oc - self.r ** 2)
        with np.errstate(invalid="ignore"):
            t = (-b - np.sqrt(disc)) / a
        return np.where((disc >= 0) & (t > 1e-6), t, np.inf)

    def normal(self, o, P):
        return (P - self.c) / self.r


class _Cylinder:
    """A vertical (Y-axis) cylinder without caps, between heights ymin and ymax."""

    def __init__(self, cx, cz, r, ymin, ymax):
        self.cx, self.cz, self.r, self.ymin, self.ymax = float(cx), float(cz), float(r), ymin, ymax

    def t(self, o, D):
        ox, oz = o[0] - self.cx, o[2] - self.cz
        a = D[:, 0] ** 2 + D[:, 2] ** 2
        b = D[:, 0] * ox + D[:, 2] * oz
        disc = b * b - a * (ox * ox + oz * oz - self.r ** 2)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = (-b - np.sqrt(disc)) / a
            y = o[1] + t * D[:, 1]
        return np.where((disc >= 0) & (t > 1e-6) & (y >= self.ymin) & (y <= self.ymax), t, np.inf)

    def normal(self, o, P):
        return np.stack([(P[:, 0] - self.cx) / self.r, np.zeros(len(P)), (P[:, 2] - self.cz) / self.r], axis=1)


class _Box:
    """An axis-aligned box (slab intersection)."""

    def __init__(self, lo, hi):
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)

    def t(self, o, D):
        tmin = np.full(len(D), -np.inf)
        tmax = np.full(len(D), np.inf)
        for ax in range(3):  # per axis (3 iterations), columns are faster than axis=1 reductions
            d = D[:, ax]
            ds = np.where(d == 0, 1e-300, d)  # a zero component acts as +-inf slab distances
            with np.errstate(over="ignore"):
                t1 = (self.lo[ax] - o[ax]) / ds
                t2 = (self.hi[ax] - o[ax]) / ds
            np.maximum(tmin, np.minimum(t1, t2), out=tmin)
            np.minimum(tmax, np.maximum(t1, t2), out=tmax)
        return np.where((tmax >= tmin) & (tmin > 1e-6), tmin, np.inf)

    def normal(self, o, P):
        dist = np.concatenate([np.abs(P - self.lo), np.abs(P - self.hi)], axis=1)
        face = np.argmin(dist, axis=1)
        n = np.zeros_like(P)
        n[np.arange(len(P)), face % 3] = np.where(face < 3, -1.0, 1.0)
        return n


# --------------------------------------------------------------------------- materials

def _material(rng, depth: float, focal: float, k: int = 16) -> dict:
    """A solid texture: ``k`` 3-D sinusoids with wavelengths of 3-40 px at ``depth``, random colours."""
    lam_px = np.exp(rng.uniform(np.log(3.0), np.log(40.0), k))
    lam_w = lam_px * depth / focal
    dirs = rng.standard_normal((k, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    omega = dirs * (2 * np.pi / lam_w)[:, None]
    amp = np.sqrt(lam_px)
    amp *= 50.0 / np.sqrt(0.5 * np.sum(amp ** 2))  # std of the sum ~ 50 grey levels
    colours = 0.55 + 0.45 * rng.random((k, 3))
    base = 70.0 + 110.0 * rng.random(3)
    return {"omega": omega.astype(np.float32), "phase": rng.uniform(0, 2 * np.pi, k).astype(np.float32),
            "amp": (amp[:, None] * colours).astype(np.float32), "base": base.astype(np.float32)}


def _shade(P: np.ndarray, normal: np.ndarray, mat: dict, chunk: int = 1 << 17) -> np.ndarray:
    out = np.empty((len(P), 3), np.float32)
    lam = (0.45 + 0.55 * np.clip(normal @ LIGHT, 0, None)).astype(np.float32)  # Lambert; n faces the viewer
    for s in range(0, len(P), chunk):
        ph = P[s:s + chunk].astype(np.float32) @ mat["omega"].T + mat["phase"]
        tex = mat["base"] + np.sin(ph) @ mat["amp"]
        out[s:s + chunk] = tex * lam[s:s + chunk, None]
    return out


# --------------------------------------------------------------------------- scenes

def _scene(kind: str, rng: np.random.Generator, W: int, H: int):
    """A list of (primitive, material) for ``kind``; coordinates in metres-like units, y down."""
    f = FOCAL * W
    half_w = 0.5 * W / f  # tan of the half field of view
    half_h = 0.5 * H / f
    ground_y = 1.2
    objs = []

    def x_at(z, u):  # a horizontal position at depth z, u in [-1, 1] of the view
        return u * half_w * z

    if kind == "planes":
        zb = rng.uniform(20, 26)
        tilt = rng.uniform(-0.35, 0.35)
        objs.append((_Plane((0, 0, zb), (tilt, 0.0, -1.0)), zb))
        objs.append((_Plane((0, ground_y, 0), (0, -1.0, 0)), 10.0))
        for z in sorted(rng.uniform(4.0, 13.0, 4))[::-1]:
            n = np.array([rng.uniform(-0.9, 0.9), rng.uniform(-0.5, 0.3), -1.0])
            c = (x_at(z, rng.uniform(-0.6, 0.6)), rng.uniform(-0.6, 0.3) * half_h * z, z)
            objs.append((_board(c, n, rng.uniform(0.09, 0.16) * half_w * z * 2, rng.uniform(0.15, 0.3) * half_h * z * 2,
                                roll=rng.uniform(-0.4, 0.4)), z))
    elif kind == "sphere":
        zb = rng.uniform(16, 20)
        objs.append((_Plane((0, 0, zb), (rng.uniform(-0.2, 0.2), 0.0, -1.0)), zb))
        objs.append((_Plane((0, ground_y, 0), (0, -1.0, 0)), 10.0))
        zs = rng.uniform(5.0, 6.5)
        r = rng.uniform(0.9, 1.2)
        objs.append((_Sphere((x_at(zs, rng.uniform(-0.5, -0.2)), ground_y - r - rng.uniform(0.0, 0.3), zs), r), zs))
        zc = rng.uniform(7.5, 9.5)
        objs.append((_Cylinder(x_at(zc, rng.uniform(0.25, 0.55)), zc, rng.uniform(0.5, 0.8), -50.0, ground_y), zc))
        zb2 = rng.uniform(3.2, 4.0)
        r2 = rng.uniform(0.3, 0.45)
        objs.append((_Sphere((x_at(zb2, rng.uniform(0.0, 0.3)), ground_y - r2, zb2), r2), zb2))
    elif kind == "boxes":
        zb = rng.uniform(18, 22)
        objs.append((_Plane((0, 0, zb), (0.0, 0.0, -1.0)), zb))
        objs.append((_Plane((0, ground_y, 0), (0, -1.0, 0)), 10.0))
        for i, z in enumerate(sorted(rng.uniform(3.5, 14.0, 4))[::-1]):
            w = rng.uniform(0.15, 0.3) * half_w * z * 2
            h = rng.uniform(0.3, 0.7) * (ground_y + half_h * z)
            d = rng.uniform(0.5, 2.0)
            xc = x_at(z, rng.uniform(-0.7, 0.7))
            objs.append((_Box((xc - w / 2, ground_y - h, z), (xc + w / 2, ground_y + 0.01, z + d)), z))
    else:
        raise ConfigError(f"render_scene: unknown scene kind {kind!r}, expected one of {', '.join(KINDS)}")
    return [(prim, _material(rng, depth, f)) for prim, depth in objs]


def _cast(scene, o: np.ndarray, D: np.ndarray):
    """Nearest hit over the scene: (t, index of the primitive hit, -1 = miss)."""
    t_best = np.full(len(D), np.inf)
    idx = np.full(len(D), -1, np.int32)
    for i, (prim, _) in enumerate(scene):
        t = prim.t(o, D)
        closer = t < t_best
        t_best = np.where(closer, t, t_best)
        idx[closer] = i
    return t_best, idx


def _rays(xs: np.ndarray, ys: np.ndarray, W: int, H: int, f: float) -> np.ndarray:
    cx, cy = (W - 1) / 2.0, (H - 1) / 2.0
    return np.stack([(xs - cx) / f, (ys - cy) / f, np.ones_like(xs)], axis=1)


def _render_view(scene, o, W, H, f, ss: int) -> np.ndarray:
    """Colour image (H, W, 3) float32 averaged over ss x ss sub-samples per pixel."""
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    acc = np.zeros((H * W, 3), np.float32)
    offs = (np.arange(ss) + 0.5) / ss - 0.5
    for dy in offs:
        for dx in offs:
            D = _rays((xx + dx).ravel(), (yy + dy).ravel(), W, H, f)
            t, idx = _cast(scene, o, D)
            if (idx < 0).any():
                raise RuntimeError("render_scene: a ray hit nothing (the scene must enclose the view)")
            P = o + t[:, None] * D
            col = np.empty((len(D), 3), np.float32)
            for i, (prim, mat) in enumerate(scene):
                sel = idx == i
                if sel.any():
                    col[sel] = _shade(P[sel], prim.normal(o, P[sel]), mat)
            acc += col
    return (acc / (ss * ss)).reshape(H, W, 3)


def render_scene(kind: str, seed: int = 0, shape: Tuple[int, int] = (288, 384)) -> Dict[str, np.ndarray]:
    """Render a procedural stereo scene; deterministic in ``(kind, seed, shape)``.

    ``kind``: ``"planes"``, ``"sphere"`` or ``"boxes"``. ``shape`` = (H, W);
    any size works (e.g. KITTI's 375 x 1242 for stress tests). Rectified
    pinhole pair: focal ``0.8 W`` px, principal point at the image centre,
    the right camera displaced along +x, disparities of about
    ``0.015 W .. 0.15 W`` px (a background wall bounds every view).

    Returns ``left``, ``right``: uint8 (H, W, 3) RGB; ``gt``: float32 (H, W)
    left-view disparity in pixels (exact, every pixel valid) such that the
    point seen at left pixel (y, x) appears at right pixel (y, x - gt);
    ``noc``: bool (H, W), True where that point is visible in the right view
    (not occluded and inside the image); ``ndisp``: an int multiple of 16
    above the largest disparity.
    """
    H, W = int(shape[0]), int(shape[1])
    if H < 16 or W < 16:
        raise ConfigError(f"render_scene: shape {shape} too small, expected at least 16 x 16")
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(kind.encode())])
    f = FOCAL * W
    B = BASELINE
    scene = _scene(kind, rng, W, H)
    oL, oR = np.zeros(3), np.array([B, 0.0, 0.0])
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    D = _rays(xx.ravel(), yy.ravel(), W, H, f)
    z, _ = _cast(scene, oL, D)
    disp = f * B / z
    # visibility in the right view: the right ray through the projection of the same point must hit it first
    xr = xx.ravel() - disp
    zr, _ = _cast(scene, oR, _rays(xr, yy.ravel(), W, H, f))
    noc = (zr >= z * (1 - 1e-6)) & (xr >= 0) & (xr <= W - 1)
    left = _render_view(scene, oL, W, H, f, SUPERSAMPLE)
    right = _render_view(scene, oR, W, H, f, SUPERSAMPLE)
    left += rng.normal(0, SENSOR_NOISE, left.shape).astype(np.float32)
    right += rng.normal(0, SENSOR_NOISE, right.shape).astype(np.float32)
    gt = disp.reshape(H, W).astype(np.float32)
    return {"left": np.clip(np.rint(left), 0, 255).astype(np.uint8),
            "right": np.clip(np.rint(right), 0, 255).astype(np.uint8),
            "gt": gt, "noc": noc.reshape(H, W),
            "ndisp": int(16 * math.ceil((float(gt.max()) + 1) / 16))}


# --------------------------------------------------------------------------- files

def _write_png(path: Path, img: np.ndarray) -> None:
    import cv2

    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise DatasetError(f"{path}: cannot encode PNG")
    path.write_bytes(buf.tobytes())


def _frame_data(frame_id: str) -> dict:
    if frame_id == "motorcycle":
        from skimage import data as skdata

        left, right, disp = skdata.stereo_motorcycle()
        disp = np.asarray(disp, np.float32)
        disp = np.where(np.isfinite(disp) & (disp > 0), disp, np.inf).astype(np.float32)
        fin = disp[np.isfinite(disp)]
        return {"left": left, "right": right, "gt": disp, "noc": None,
                "ndisp": int(16 * math.ceil((float(fin.max()) + 1) / 16)),
                "meta": {"source": "scikit-image skimage.data.stereo_motorcycle(): Middlebury 2014 Motorcycle, "
                                   "quarter resolution", "generated": False,
                         "citation": "Scharstein et al., High-resolution stereo datasets with subpixel-accurate "
                                     "ground truth, GCPR 2014"}}
    seed, shape = GENERATED[frame_id]
    r = render_scene(frame_id, seed, shape)
    return {**r, "meta": {"source": f"confbench.datasets.sample.render_scene({frame_id!r}, seed={seed}, shape={shape})",
                          "generated": True, "seed": seed, "shape": list(shape)}}


def _write_frame(folder: Path, frame_id: str) -> None:
    """Generate one frame into ``folder/frame_id`` atomically (temp folder + rename)."""
    from ..io.pfm import write_pfm

    final = folder / frame_id
    folder.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{frame_id}.", suffix=".tmp", dir=folder))
    try:
        d = _frame_data(frame_id)
        _write_png(tmp / "left.png", d["left"])
        _write_png(tmp / "right.png", d["right"])
        write_pfm(tmp / "disp0GT.pfm", d["gt"])
        if d["noc"] is not None:
            _write_png(tmp / "noc.png", np.where(d["noc"], 255, 0).astype(np.uint8))
        meta = dict(d["meta"], version=VERSION, frame_id=frame_id, ndisp=d["ndisp"],
                    shape=list(d["gt"].shape))
        (tmp / "meta.json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
        for p in tmp.iterdir():  # mkstemp/mkdtemp create private files; the cache may be shared
            os.chmod(p, 0o644)
        os.chmod(tmp, 0o755)
        try:
            os.rename(tmp, final)
        except OSError:
            if not _complete(final):  # not a concurrent winner: a stale or broken folder
                shutil.rmtree(final, ignore_errors=True)
                os.rename(tmp, final)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _read_meta(frame_dir: Path) -> Optional[dict]:
    try:
        return json.loads((frame_dir / "meta.json").read_text())
    except (OSError, ValueError):
        return None


def _complete(frame_dir: Path) -> bool:
    meta = _read_meta(frame_dir)
    if meta is None or meta.get("version") != VERSION:
        return False
    need = ["left.png", "right.png", "disp0GT.pfm"] + (["noc.png"] if meta.get("generated") else [])
    return all((frame_dir / n).is_file() for n in need)


def ensure_sample(folder: Optional[Path] = None, frame_ids=SPLITS["all"]) -> Path:
    """Generate the missing frames of the sample into ``folder`` (default: the cache) and return it."""
    folder = Path(folder) if folder is not None else cache_root() / FOLDER
    for fid in frame_ids:
        if not _complete(folder / fid):
            # checked again: another process may have renamed its complete frame in meanwhile
            # (it may be reading it); only a broken folder is removed
            if (folder / fid).exists() and not _complete(folder / fid):
                shutil.rmtree(folder / fid, ignore_errors=True)
            _write_frame(folder, fid)
    return folder


@register_dataset
class SampleDataset(DatasetAdapter):
    name = "sample"
    description = ("bundled default: Middlebury 2014 Motorcycle (from scikit-image) + 3 rendered scenes with exact GT "
                   "(generated once into the cache)")
    layout = ("generated automatically: <root or $CONFBENCH_CACHE/sample-v1>/<frame>/{left.png, right.png, "
              "disp0GT.pfm, noc.png, meta.json}; frames boxes, motorcycle, planes, sphere")
    needs_root = False

    def _root(self, root) -> Optional[Path]:
        if root is None:
            return None
        root = Path(root).expanduser()
        if root.exists() and not root.is_dir():
            raise DatasetError(f"{self.name}: root {root} exists and is not a folder")
        return root

    def discover(self, root: Optional[Path], split: Optional[str] = None):
        if split not in SPLITS:
            raise DatasetError(f"{self.name}: unknown split {split!r}, expected one of "
                               f"{', '.join(s for s in SPLITS if s)}")
        ids = SPLITS[split]
        folder = ensure_sample(root, ids)
        frames: List[Frame] = []
        problems: List[str] = []
        for fid in ids:
            d = folder / fid
            meta = _read_meta(d)
            if meta is None:
                problems.append(f"{d}/meta.json: missing or unreadable")
                continue
            masks = {"noc": MaskFile(d / "noc.png", (255,), "png")} if meta.get("generated") else {}
            frames.append(Frame(dataset=self.name, frame_id=fid, left_path=d / "left.png", right_path=d / "right.png",
                                gt=DispFile(d / "disp0GT.pfm", fmt="pfm"), masks=masks, ndisp=meta.get("ndisp"),
                                meta={k: meta[k] for k in ("source", "generated", "citation", "seed") if k in meta}))
        return frames, problems
