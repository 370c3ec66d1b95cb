"""Reliability evidence for confbench: fuzzing, kill -9 in the middle of a run, bad inputs.

    python benchmarks/reliability.py [--quick] [--out results/reliability] [--seed 0]

writes ``<out>/README.md`` (the tables), ``<out>/outcomes.json`` (every raw
outcome: per fuzz case the reader, seed file, mutation and outcome; per kill
cycle the counts; per bad-input scenario the exit code and message) and
``<out>/fuzz_cases.csv.gz`` (one row per fuzz case; ``pandas.read_csv`` reads it).

1. **Fuzzing.** Valid seed files (PFM little/big endian and 3-channel, KITTI
   uint16 PNG, 8-bit/RGB/colour-mapped PNG, masks, float/uint16 TIFF, JPEG,
   npy, npz) are mutated (truncated, zeroed, bytes flipped, garbage inserted,
   headers edited with a *valid* PNG CRC, PFM/npy headers rewritten, replaced
   by another format's bytes, emptied) and fed to every reader. Outcome per
   file: ``error`` (a ConfbenchError subclass was raised), ``ok`` (a read
   whose dtype/shape/value conventions hold) or ``other`` (any other
   exception, or a read breaking the conventions). Dataset trees (kitti2015,
   middlebury, folder) are built in a temp dir, mutated (files truncated,
   zeroed, swapped, deleted, resized, replaced by garbage, by a folder, ...)
   and run through ``confbench datasets check`` (in-process ``cli.main``) and,
   for a subset, ``confbench run``. A check that says "layout OK" is then
   verified by loading every frame; a failure there counts as ``other``.
2. **kill -9.** ``confbench run`` on a generated dataset as a subprocess,
   SIGKILLed at random moments (after a random number of newly written tasks
   plus a random delay), restarted with the same command until complete, then
   compared with an uninterrupted reference run.
3. **Bad inputs.** The mistakes users really make, through the real CLI: the
   exit code and the one-line message (or the counted skip) of each.

Everything runs on generated data (no shared files needed); the full run
takes a few minutes on 2 cores, ``--quick`` well under one.
"""
from __future__ import annotations

import argparse
import contextlib
import csv
import hashlib
import io
import json
import os
import platform
import random
import re
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from collections import Counter, defaultdict
from pathlib import Path
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT / "tests") not in sys.path:  # run as a script (benchmarks/reliability.py); under pytest it is there
    sys.path.insert(0, str(ROOT / "tests"))
os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")  # before cv2 is imported


@contextlib.contextmanager
def quiet_fd2(enabled: bool = True):
    """Send file descriptor 2 to /dev/null (libpng/libtiff print decoder complaints straight to it)."""
    if not enabled:
        yield
        return
    sys.stderr.flush()
    saved = os.dup(2)
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 2)
    try:
        yield
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
        os.close(null)


# =============================================================================== seeds


def _disp(h=12, w=17, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    d = rng.uniform(1, 90, (h, w)).astype(np.float32)
    d[0, :3] = np.nan
    return d


def _png(arr) -> bytes:
    import cv2

    ok, enc = cv2.imencode(".png", arr)
    assert ok
    return enc.tobytes()


def _npy(arr) -> bytes:
    b = io.BytesIO()
    np.save(b, arr)
    return b.getvalue()


def make_seeds() -> Dict[str, Tuple[str, bytes]]:
    """name -> (suffix, bytes): valid files every reader family starts from."""
    import cv2

    from confbench.io.png import encode_kitti

    d = _disp()
    rgb = np.random.default_rng(1).integers(0, 255, d.shape + (3,), dtype=np.uint8)
    u8 = np.nan_to_num(d / 90 * 255).astype(np.uint8)
    s = {}
    body = np.ascontiguousarray(np.nan_to_num(d, nan=np.inf)[::-1])
    s["pfm_le"] = (".pfm", b"Pf\n17 12\n-1.0\n" + body.astype("<f4").tobytes())
    s["pfm_be"] = (".pfm", b"Pf\n17 12\n1.0\n" + body.astype(">f4").tobytes())
    s["pfm_rgb"] = (".pfm", b"PF\n17 12\n-1.0\n" + np.repeat(body[..., None], 3, 2).astype("<f4").tobytes())
    s["kitti_png16"] = (".png", _png(encode_kitti(d)))
    s["gray_png8"] = (".png", _png(u8))
    s["rgb_png8"] = (".png", _png(rgb))
    s["rgba_png8"] = (".png", _png(np.dstack([rgb, np.full(d.shape, 255, np.uint8)])))
    s["colourmap_png"] = (".png", _png(cv2.applyColorMap(u8, cv2.COLORMAP_JET)))
    s["mask_png"] = (".png", _png(np.where(u8 > 100, 255, 0).astype(np.uint8)))
    s["gray_png16"] = (".png", _png((np.nan_to_num(d) * 100).astype(np.uint16)))
    s["tiff_f32"] = (".tif", cv2.imencode(".tiff", np.nan_to_num(d))[1].tobytes())
    s["tiff_u16"] = (".tif", cv2.imencode(".tiff", encode_kitti(d))[1].tobytes())
    s["jpeg"] = (".jpg", cv2.imencode(".jpg", rgb)[1].tobytes())
    s["npy_f32"] = (".npy", _npy(d))
    s["npy_chw"] = (".npy", _npy(d[None]))
    s["npy_bool"] = (".npy", _npy(u8 > 100))
    s["npy_i16"] = (".npy", _npy(u8.astype(np.int16) - 100))
    b = io.BytesIO()
    np.savez(b, disparity=d, other=d[:2])
    s["npz_two"] = (".npz", b.getvalue())
    b = io.BytesIO()
    np.savez_compressed(b, d)
    s["npz_one"] = (".npz", b.getvalue())
    return s


# =============================================================================== mutations


def _png_chunks(buf: bytes):
    if not buf.startswith(b"\x89PNG\r\n\x1a\n"):
        return None
    out, i = [], 8
    while i + 8 <= len(buf):
        n = struct.unpack(">I", buf[i:i + 4])[0]
        t = buf[i + 4:i + 8]
        out.append((t, buf[i + 8:i + 8 + n]))
        i += 12 + n
    return out


def _png_build(chunks) -> bytes:
    b = b"\x89PNG\r\n\x1a\n"
    for t, data in chunks:
        b += struct.pack(">I", len(data)) + t + data + struct.pack(">I", zlib.crc32(t + data) & 0xFFFFFFFF)
    return b


def mut_png_header(rng: random.Random, buf: bytes) -> bytes:
    """Edit IHDR (size, bit depth, colour type) keeping a valid CRC, so libpng gets past the CRC check."""
    ch = _png_chunks(buf)
    if not ch or ch[0][0] != b"IHDR" or len(ch[0][1]) != 13:
        return mut_flip(rng, buf)
    w, h, bd, ct, cm, fm, im = struct.unpack(">IIBBBBB", ch[0][1])
    k = rng.randrange(5)
    if k == 0:
        w = rng.choice([0, 1, w + 1, w * 2, 1 << 16, 1 << 24, 0x7FFFFFFF])
    elif k == 1:
        h = rng.choice([0, 1, h - 1, h * 3, 1 << 16, 1 << 24])
    elif k == 2:
        bd = rng.choice([1, 2, 4, 8, 16, 3, 32])
    elif k == 3:
        ct = rng.choice([0, 2, 3, 4, 6, 1, 7])
    else:
        im = rng.choice([0, 1, 2])
    ch[0] = (b"IHDR", struct.pack(">IIBBBBB", w, h, bd, ct, cm, fm, im))
    if rng.random() < 0.3:  # also damage the image data, with a valid CRC
        for j, (t, data) in enumerate(ch):
            if t == b"IDAT" and data:
                dd = bytearray(data)
                dd[rng.randrange(len(dd))] = rng.randrange(256)
                ch[j] = (t, bytes(dd))
    return _png_build(ch)


def mut_pfm_header(rng: random.Random, buf: bytes) -> bytes:
    """Rewrite the PFM header text: other dimensions, scale 0/nan/inf, other magic, comments, CRLF."""
    if not buf[:2] in (b"Pf", b"PF"):
        return mut_flip(rng, buf)
    parts = buf.split(b"\n", 3)
    if len(parts) < 4:
        return mut_flip(rng, buf)
    magic, dims, scale, body = parts
    k = rng.randrange(6)
    if k == 0:
        dims = rng.choice([b"17 11", b"16 12", b"0 12", b"-17 12", b"17", b"1048577 1", b"99999999 99999999", b"a b"])
    elif k == 1:
        scale = rng.choice([b"0", b"nan", b"inf", b"-inf", b"x", b"1e309", b"-0.0"])
    elif k == 2:
        magic = rng.choice([b"PF", b"Pf", b"P5", b"pf", b""])
    elif k == 3:
        return magic + b"\n# comment\n" + dims + b"\r\n" + scale + b"\r\n" + body
    elif k == 4:
        return magic + b" " + dims + b" " + scale + b" " + body  # one-line header
    else:
        body = body[: rng.randrange(len(body) + 1)]
    return magic + b"\n" + dims + b"\n" + scale + b"\n" + body


def mut_npy_header(rng: random.Random, buf: bytes) -> bytes:
    """Edit the .npy header dict: shape, dtype, order, version, header length."""
    if not buf.startswith(b"\x93NUMPY"):
        return mut_flip(rng, buf)
    hl = struct.unpack("<H", buf[8:10])[0]
    header = buf[10:10 + hl].decode("latin1")
    body = buf[10 + hl:]
    k = rng.randrange(6)
    if k == 0:
        header = header.replace("(12, 17)", rng.choice(["(12, 18)", "(1200, 1700)", "(0, 17)", "(12,)", "(2, 2, 2, 2, 2)", "(-1, 17)"]))
    elif k == 1:
        header = header.replace("'<f4'", rng.choice(["'<f8'", "'|O'", "'<c8'", "'<U4'", "'V4'", "'>f4'", "'<M8[s]'"]))
    elif k == 2:
        header = header.replace("False", "True")
    elif k == 3:
        return buf[:6] + bytes([rng.choice([0, 2, 3, 9]), 0]) + buf[8:]
    elif k == 4:
        return buf[:8] + struct.pack("<H", rng.randrange(0, 0xFFFF)) + buf[10:]
    else:
        header = header.replace("{", "{'x': __import__('os'), ", 1)
    hb = header.encode("latin1")
    return buf[:8] + struct.pack("<H", len(hb)) + hb + body


def mut_truncate(rng, buf):
    return buf[: rng.randrange(len(buf) + 1)]


def mut_zero(rng, buf):
    b = bytearray(buf)
    i = rng.randrange(len(b) + 1)
    j = min(len(b), i + rng.choice([1, 8, 64, 1 << 20]))
    b[i:j] = bytes(j - i)
    return bytes(b)


def mut_flip(rng, buf):
    b = bytearray(buf)
    for _ in range(rng.randint(1, 8)):
        if b:
            b[rng.randrange(len(b))] = rng.randrange(256)
    return bytes(b)


def mut_insert(rng, buf):
    i = rng.randrange(len(buf) + 1)
    return buf[:i] + bytes(rng.randrange(256) for _ in range(rng.randint(1, 32))) + buf[i:]


def mut_delete(rng, buf):
    i = rng.randrange(len(buf) + 1)
    return buf[:i] + buf[i + rng.randint(1, 64):]


def mut_header_bytes(rng, buf):
    b = bytearray(buf)
    for _ in range(rng.randint(1, 3)):
        if b:
            b[rng.randrange(min(64, len(b)))] = rng.randrange(256)
    return bytes(b)


def mut_garbage(rng, buf):
    return bytes(rng.randrange(256) for _ in range(rng.choice([0, 1, 7, 64, len(buf)])))


def mut_empty(rng, buf):
    return b""


MUTATIONS: Dict[str, Callable] = {
    "truncate": mut_truncate, "zero": mut_zero, "flip": mut_flip, "insert": mut_insert, "delete": mut_delete,
    "header-bytes": mut_header_bytes, "garbage": mut_garbage, "empty": mut_empty,
    "png-ihdr-crc-ok": mut_png_header, "pfm-header": mut_pfm_header, "npy-header": mut_npy_header,
}


# =============================================================================== readers and their conventions


class Violation(Exception):
    """A read that returned something breaking confbench's conventions."""


def _need(cond, what):
    if not cond:
        raise Violation(what)


def v_disp(a):
    _need(isinstance(a, np.ndarray) and a.dtype == np.float32 and a.ndim == 2 and a.size > 0,
          f"expected float32 (H, W), got {getattr(a, 'dtype', type(a))} {getattr(a, 'shape', '')}")
    fin = np.isfinite(a)
    _need(np.all(np.isnan(a) | (fin & (a > 0))), "disparity holds non-NaN invalid values (<= 0 or inf)")


def v_float2d(a, allow_inf=False):
    _need(isinstance(a, np.ndarray) and a.dtype == np.float32 and a.ndim == 2 and a.size > 0,
          f"expected float32 (H, W), got {getattr(a, 'dtype', type(a))} {getattr(a, 'shape', '')}")
    if not allow_inf:
        _need(not np.isinf(a).any(), "map holds +-inf (non-finite must be NaN)")


def v_pfm(a):
    _need(isinstance(a, np.ndarray) and a.dtype == np.float32 and a.size > 0 and
          (a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 3)), f"expected float32 (H, W[, 3]), got {a.dtype} {a.shape}")


def v_image(a):
    _need(isinstance(a, np.ndarray) and a.dtype == np.uint8 and a.ndim == 3 and a.shape[2] == 3 and a.size > 0,
          f"expected uint8 (H, W, 3), got {getattr(a, 'dtype', type(a))} {getattr(a, 'shape', '')}")


def v_mask(a):
    _need(isinstance(a, np.ndarray) and a.dtype == np.bool_ and a.ndim == 2 and a.size > 0,
          f"expected bool (H, W), got {getattr(a, 'dtype', type(a))} {getattr(a, 'shape', '')}")


def v_numeric(a):
    _need(isinstance(a, np.ndarray) and a.dtype.kind in "biuf", f"expected a real-number array, got {a.dtype}")


def v_float_any(a):
    _need(isinstance(a, np.ndarray) and a.dtype == np.float32, f"expected float32, got {a.dtype}")


def v_size(a):
    _need(isinstance(a, tuple) and len(a) == 2 and all(isinstance(x, int) and x > 0 for x in a),
          f"expected (H, W) positive ints, got {a!r}")


def make_readers():
    """(name, suffixes, seed names, reader(path), validator)."""
    from confbench.inputs.predictions import FileLayout
    from confbench.io import (image_size, read_array, read_disparity, read_image, read_kitti_png, read_mask,
                              read_npy, read_npz, read_pfm, read_scaled_png, read_tiff)
    from confbench.methods.precomputed import read_confidence
    from confbench.reldepth.files import read_reldepth_file

    pfm = ["pfm_le", "pfm_be", "pfm_rgb"]
    png16 = ["kitti_png16", "gray_png16"]
    png8 = ["gray_png8", "rgb_png8", "rgba_png8", "colourmap_png", "mask_png"]
    npy = ["npy_f32", "npy_chw", "npy_bool", "npy_i16"]
    npz = ["npz_two", "npz_one"]
    tif = ["tiff_f32", "tiff_u16"]
    allp = pfm + png16 + png8 + npy + npz + tif + ["jpeg"]
    mixed = {".pfm": pfm, ".png": png16 + png8, ".npy": npy, ".npz": npz, ".tif": tif, ".jpg": ["jpeg"]}

    def lay(kind, fmt="auto", **kw):
        return lambda p: FileLayout(p.parent, kind=kind, fmt=fmt, **kw).read(p)

    R = [
        ("read_pfm", [".pfm"], pfm, read_pfm, v_pfm),
        ("read_kitti_png", [".png"], png16 + png8, read_kitti_png, v_float2d),
        ("read_scaled_png(scale=4, invalid=7)", [".png", ".tif"], png16 + png8 + tif,
         lambda p: read_scaled_png(p, 4.0, invalid=7), v_float2d),
        ("read_disparity fmt=pfm", [".pfm"], pfm, lambda p: read_disparity(p, fmt="pfm"), v_disp),
        ("read_disparity fmt=kitti", [".png"], png16 + png8, lambda p: read_disparity(p, fmt="kitti"), v_disp),
        ("read_disparity fmt=png scale=256", [".png"], png16 + png8,
         lambda p: read_disparity(p, fmt="png", scale=256), v_disp),
        ("read_disparity fmt=npy", [".npy"], npy, lambda p: read_disparity(p, fmt="npy"), v_disp),
        ("read_disparity fmt=npz", [".npz"], npz, lambda p: read_disparity(p, fmt="npz"), v_disp),
        ("read_disparity fmt=tiff", [".tif"], tif, lambda p: read_disparity(p, fmt="tiff"), v_disp),
        ("read_disparity fmt=auto", [".pfm", ".png", ".npy", ".npz", ".tif"], allp, read_disparity, v_disp),
        ("read_disparity negate=True", [".pfm", ".npy"], pfm + npy, lambda p: read_disparity(p, negate=True), v_disp),
        ("read_image", [".png", ".jpg", ".tif"], png8 + png16 + ["jpeg"] + tif, read_image, v_image),
        ("image_size", [".png", ".jpg"], png8 + png16 + ["jpeg"], image_size, v_size),
        ("read_mask fmt=png", [".png"], png8 + png16, read_mask, v_mask),
        ("read_mask fmt=kitti-valid", [".png"], png16 + png8, lambda p: read_mask(p, fmt="kitti-valid"), v_mask),
        ("read_mask fmt=npy", [".npy"], npy, lambda p: read_mask(p, fmt="npy"), v_mask),
        ("read_npy", [".npy"], npy, read_npy, v_numeric),
        ("read_npz", [".npz"], npz, read_npz, v_numeric),
        ("read_array", [".npy", ".npz"], npy + npz, read_array, v_float_any),
        ("read_tiff", [".tif"], tif, read_tiff, lambda a: v_float2d(a, allow_inf=True)),
        ("FileLayout(kind=disparity).read", [".pfm", ".png", ".npy", ".npz", ".tif"], allp, lay("disparity"), v_disp),
        ("FileLayout(kind=relative depth).read", [".pfm", ".png", ".npy", ".npz", ".tif"], allp,
         lay("relative depth"), v_float2d),
        ("FileLayout(kind=confidence).read", [".pfm", ".png", ".npy", ".npz", ".tif"], allp,
         lay("confidence"), v_float2d),
        ("FileLayout(kind=confidence, fmt=png, scale=65535).read", [".png"], png16 + png8,
         lay("confidence", fmt="png", scale=65535), v_float2d),
        ("read_confidence", [".pfm", ".png", ".npy", ".npz", ".tif"], allp, read_confidence, v_float2d),
        ("read_reldepth_file", [".pfm", ".png", ".npy", ".npz", ".tif"], allp, read_reldepth_file, v_float2d),
    ]
    return R, mixed


def classify(call: Callable[[], object], validator, path: Path):
    """('error'|'ok'|'other', detail, names_file)."""
    from confbench.errors import ConfbenchError

    try:
        out = call()
    except ConfbenchError as exc:
        msg = str(exc)
        return "error", f"{type(exc).__name__}: {msg[:300]}", (path.name in msg)
    except MemoryError as exc:
        return "other", f"MemoryError: {exc}", False
    except Exception as exc:  # anything else is a bug
        return "other", f"{type(exc).__name__}: {str(exc)[:300]}", False
    try:
        validator(out)
    except Violation as exc:
        return "other", f"convention broken: {exc}", False
    return "ok", "", True


def fuzz_readers(n: int, rng: random.Random, tmp: Path) -> List[dict]:
    """``n`` mutated files spread over every reader; one outcome dict per file."""
    seeds = make_seeds()
    readers, mixed = make_readers()
    cases = []
    tmp.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        name, sufs, seed_names, reader, validator = readers[i % len(readers)]
        suffix = rng.choice(sufs)
        r = rng.random()
        if r < 0.08:  # another format's bytes under this name (a swapped / misnamed file)
            seed = rng.choice(list(seeds))
            muts = ["swap"]
            data = seeds[seed][1]
        else:
            pool = [s for s in seed_names if seeds[s][0] == suffix] or seed_names
            seed = rng.choice(pool)
            data = seeds[seed][1]
            muts = []
            nm = 0 if r < 0.12 else rng.choice([1, 1, 1, 2, 3])  # a few unmutated seeds: the 'ok' baseline
            for _ in range(nm):
                m = rng.choice(list(MUTATIONS))
                if m.startswith("png") and not data.startswith(b"\x89PNG"):
                    m = "flip"
                if m.startswith("pfm") and data[:2] not in (b"Pf", b"PF"):
                    m = "truncate"
                if m.startswith("npy") and not data.startswith(b"\x93NUMPY"):
                    m = "zero"
                try:
                    data = MUTATIONS[m](rng, data)
                except (struct.error, ValueError, IndexError):  # a structure-aware edit on an already broken file
                    m = "flip"
                    data = mut_flip(rng, data)
                muts.append(m)
        p = tmp / f"case{i % 64}{suffix}"
        p.write_bytes(data)
        outcome, detail, named = classify(lambda: reader(p), validator, p)
        rec = {"i": i, "reader": name, "suffix": suffix, "seed": seed, "mutations": "+".join(muts) or "none",
               "bytes": len(data), "outcome": outcome, "detail": detail, "names_file": named}
        if outcome == "other":
            rec["sha256"] = hashlib.sha256(data).hexdigest()
            crash_dir = tmp.parent / "crashers"
            crash_dir.mkdir(exist_ok=True)
            (crash_dir / f"{rec['sha256'][:16]}{suffix}").write_bytes(data)
        cases.append(rec)
    return cases


# =============================================================================== dataset trees


def build_kitti2015(root: Path, n: int = 3, shape=(24, 40)) -> Path:
    import cv2

    from confbench.datasets.sample import render_scene
    from confbench.io import write_kitti_png

    base = root / "training"
    for sub in ("image_2", "image_3", "disp_occ_0", "disp_noc_0"):
        (base / sub).mkdir(parents=True, exist_ok=True)
    for i in range(n):
        sc = render_scene(("planes", "sphere", "boxes")[i % 3], seed=i, shape=shape)
        fid = f"{i:06d}_10"
        cv2.imwrite(str(base / "image_2" / f"{fid}.png"), cv2.cvtColor(sc["left"], cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(base / "image_3" / f"{fid}.png"), cv2.cvtColor(sc["right"], cv2.COLOR_RGB2BGR))
        write_kitti_png(base / "disp_occ_0" / f"{fid}.png", sc["gt"])
        write_kitti_png(base / "disp_noc_0" / f"{fid}.png", np.where(sc["noc"], sc["gt"], np.nan))
    return root


def build_middlebury(root: Path, n: int = 2, shape=(24, 40)) -> Path:
    import cv2

    from confbench.datasets.sample import render_scene
    from confbench.io import write_pfm

    for i in range(n):
        sc = render_scene(("planes", "sphere", "boxes")[i % 3], seed=10 + i, shape=shape)
        sd = root / "MiddEval3" / "trainingQ" / f"Scene{i}"
        sd.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(sd / "im0.png"), cv2.cvtColor(sc["left"], cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(sd / "im1.png"), cv2.cvtColor(sc["right"], cv2.COLOR_RGB2BGR))
        write_pfm(sd / "disp0GT.pfm", sc["gt"])
        cv2.imwrite(str(sd / "mask0nocc.png"), np.where(sc["noc"], 255, 128).astype(np.uint8))
        (sd / "calib.txt").write_text(f"cam0=[1 0 0; 0 1 0; 0 0 1]\ndoffs=0\nbaseline=100\nwidth={shape[1]}\n"
                                      f"height={shape[0]}\nndisp={int(sc['ndisp'])}\nvmin=1\nvmax=20\n")
    return root


def build_folder(root: Path, n: int = 3, shape=(24, 40)) -> Path:
    from synth import make_folder_dataset

    return make_folder_dataset(root, n=n, shape=shape, seed=20)


TREES = {"kitti2015": build_kitti2015, "middlebury": build_middlebury, "folder": build_folder}


def _resized_like(path: Path, rng: random.Random) -> Optional[bytes]:
    """The same file re-encoded at another size (a wrong-size file), or None if it cannot be decoded."""
    import cv2

    from confbench.io import read_pfm

    try:
        if path.suffix == ".pfm":
            a = read_pfm(path)
            a = a[: max(1, a.shape[0] - rng.randint(1, 5)), :]
            return b"Pf\n%d %d\n-1.0\n" % (a.shape[1], a.shape[0]) + np.ascontiguousarray(a[::-1], "<f4").tobytes()
        img = cv2.imdecode(np.frombuffer(path.read_bytes(), np.uint8), cv2.IMREAD_UNCHANGED)
        if img is None:
            return None
        h, w = img.shape[:2]
        nh, nw = rng.choice([(h, w + 2), (h - 3, w), (h * 2, w * 2), (h // 2, w // 2)])
        return _png(cv2.resize(img, (max(1, nw), max(1, nh)), interpolation=cv2.INTER_NEAREST))
    except Exception:
        return None


def mutate_tree(root: Path, rng: random.Random) -> List[str]:
    """Apply 1-3 damaging operations to the files under ``root``; returns what was done."""
    done = []
    for _ in range(rng.choice([1, 1, 2, 3])):
        files = sorted(p for p in root.rglob("*") if p.is_file())
        dirs = sorted(p for p in root.rglob("*") if p.is_dir())
        if not files:
            break
        f = rng.choice(files)
        rel = f.relative_to(root).as_posix()
        op = rng.choice(["truncate", "zero", "garbage", "delete", "swap", "wrong-size", "empty", "flip",
                         "folder-in-place", "delete-folder", "stray-file", "rename", "text-edit", "header-bytes"])
        data = f.read_bytes()
        if op == "truncate":
            f.write_bytes(data[: rng.randrange(len(data) + 1)])
        elif op == "zero":
            f.write_bytes(bytes(len(data)))
        elif op == "garbage":
            f.write_bytes(bytes(rng.randrange(256) for _ in range(len(data))))
        elif op == "delete":
            f.unlink()
        elif op == "swap":
            g = rng.choice(files)
            gd = g.read_bytes()
            f.write_bytes(gd)
            g.write_bytes(data)
            rel += " <-> " + g.relative_to(root).as_posix()
        elif op == "wrong-size":
            b = _resized_like(f, rng)
            if b is None:
                op = "flip"
                f.write_bytes(mut_flip(rng, data))
            else:
                f.write_bytes(b)
        elif op == "empty":
            f.write_bytes(b"")
        elif op == "flip":
            f.write_bytes(mut_flip(rng, data))
        elif op == "header-bytes":
            f.write_bytes(mut_header_bytes(rng, data))
        elif op == "folder-in-place":
            f.unlink()
            f.mkdir()
        elif op == "delete-folder":
            d = rng.choice([d for d in dirs] or [f.parent])
            shutil.rmtree(d, ignore_errors=True)
            rel = d.relative_to(root).as_posix()
        elif op == "stray-file":
            stray = f.parent / rng.choice(["000099_10.png", "junk.png", "Scene9", "f999.png", ".hidden.png"])
            if rng.random() < 0.5:
                stray.write_bytes(bytes(rng.randrange(256) for _ in range(50)))
            else:
                stray.mkdir(exist_ok=True)
            rel = stray.relative_to(root).as_posix()
        elif op == "rename":
            new = f.with_name(rng.choice(["000007_10", "f0x", "Scene1", "im0", "left"]) + f.suffix)
            if not new.exists():
                f.rename(new)
                rel += " -> " + new.name
        else:  # text-edit: calib.txt / confbench-dataset.toml / anything as text
            lines = data.decode("latin1").splitlines()
            if lines:
                j = rng.randrange(len(lines))
                lines[j] = rng.choice(["", "ndisp=abc", "garbage line", "left = 'nothing/{id}.png'", "[masks.noc]",
                                       "gt_fmt = \"jpeg\"", "ndisp", "x=" + "9" * 400, "gt = 3"])
            f.write_text("\n".join(lines))
        done.append(f"{op} {rel}")
    return done


def _cli(argv: List[str]) -> Tuple[int, str, str, Optional[str]]:
    """Run ``confbench.cli.main`` in-process: (rc, stdout, stderr, escaped exception or None)."""
    from confbench.cli import main

    o, e = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
            rc = main(argv)
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 2
        return rc, o.getvalue(), e.getvalue(), None if rc in (0, 1, 2) else f"SystemExit({exc.code})"
    except BaseException as exc:  # an exception escaping main is a bug
        return -1, o.getvalue(), e.getvalue(), f"{type(exc).__name__}: {str(exc)[:300]}"
    return rc, o.getvalue(), e.getvalue(), None


def verify_loads(name: str, root: Path) -> Optional[str]:
    """After 'layout OK': every frame must load with consistent dtypes/shapes; else the first failure."""
    from confbench.datasets import get_dataset

    try:
        frames = get_dataset(name).frames(root)
        for f in frames:
            left, right = f.load_left(), f.load_right()
            gt = f.load_gt()
            masks = f.load_masks(gt)
            v_image(left)
            v_image(right)
            v_disp(gt)
            _need(left.shape == right.shape and left.shape[:2] == gt.shape, f"{f.frame_id}: sizes differ")
            for m in masks.values():
                v_mask(m)
                _need(m.shape == gt.shape, f"{f.frame_id}: mask size differs")
            _need(np.isfinite(gt).any(), f"{f.frame_id}: GT has no valid pixel")
    except Exception as exc:
        return f"{type(exc).__name__}: {str(exc)[:300]}"
    return None


def fuzz_datasets(n: int, n_run: int, rng: random.Random, tmp: Path) -> List[dict]:
    """``n`` mutated trees through ``datasets check`` (and the first ``n_run`` also through ``run``)."""
    bases = {}
    for name, build in TREES.items():
        bases[name] = build(tmp / "base" / name)
        rc, out, err, exc = _cli(["datasets", "check", "--dataset", name, "--root", str(bases[name])])
        assert rc == 0 and exc is None, f"unmutated {name} tree does not check OK: {out}{err}"
    cases = []
    for i in range(n):
        name = list(TREES)[i % len(TREES)]
        root = tmp / f"tree{i % 8}"
        shutil.rmtree(root, ignore_errors=True)
        shutil.copytree(bases[name], root)
        ops = mutate_tree(root, rng)
        rc, out, err, exc = _cli(["datasets", "check", "--dataset", name, "--root", str(root)])
        rec = {"i": i, "dataset": name, "mutations": "; ".join(ops), "rc": rc,
               "n_files": sum(1 for p in root.rglob("*") if p.is_file())}
        if exc is not None or rc not in (0, 1):
            rec.update(outcome="other", detail=exc or f"exit code {rc}: {err[-300:]}")
        elif rc == 0:
            bad = verify_loads(name, root)
            rec.update(outcome="other" if bad else "ok", detail=f"check said 'layout OK' but {bad}" if bad else "")
        else:
            probs = [l.strip() for l in out.splitlines() if l.strip().startswith("problem:")]
            errl = [l for l in err.splitlines() if l.startswith("confbench: error:")]
            rec.update(outcome="error", detail=(probs[:1] or errl[:1] or [err.strip()[-200:]])[0][:300],
                       n_problems=len(probs))
        if i < n_run:
            out_dir = tmp / "runs" / f"r{i}"
            rrc, rout, rerr, rexc = _cli(["run", "--dataset", name, "--root", str(root), "--inputs", "sgbm",
                                          "--methods", "da,lrc", "--reldepth", "none", "--out", str(out_dir),
                                          "--quiet", "--no-plots"])
            line = ([l for l in rerr.splitlines() if l.startswith("confbench: error:")] or [""])[0]
            rec.update(run_rc=rrc, run_outcome="other" if (rexc or rrc not in (0, 1)) else
                       ("ok" if rrc == 0 else "error"), run_detail=(rexc or line).replace(str(tmp), "<tmp>")[:300])
            shutil.rmtree(out_dir, ignore_errors=True)
        cases.append(rec)
    return cases


# =============================================================================== kill -9


def _task_files(out: Path) -> Dict[str, str]:
    t = out / "tasks"
    if not t.is_dir():
        return {}
    res = {}
    for p in t.rglob("frame.json"):  # one per finished task (written last)
        try:
            res[p.relative_to(t).as_posix()] = hashlib.sha256(p.read_bytes()).hexdigest()
        except OSError:
            pass
    return res


def _tmp_files(out: Path) -> int:
    return sum(1 for p in out.rglob("*.tmp")) if out.exists() else 0


def run_command(data: Path, out: Path, methods: str = "da,ddcv") -> List[str]:
    """The run that is killed (no --quiet: confbench's 'resuming: k of N' line is part of the evidence)."""
    return [sys.executable, "-m", "confbench.cli", "run", "--dataset", "folder", "--root", str(data),
            "--inputs", "sgbm,bm", "--methods", methods, "--reldepth", "simulated", "--out", str(out),
            "--no-plots"]


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def compare_folders(ref: Path, out: Path) -> dict:
    """confbench.results.compare.compare_folders plus what the kill test also checks: the run's status,
    task files and temporary files left."""
    from confbench.results.compare import compare_folders as compare

    res = compare(ref, out)
    meta = json.loads((out / "run.json").read_text())
    res["status"] = meta.get("status")
    res["task_files"] = len(_task_files(out))
    res["task_files_ref"] = len(_task_files(ref))
    res["tmp_files_left"] = sorted(p.relative_to(out).as_posix() for p in out.rglob("*.tmp"))
    return res


def kill_test(tmp: Path, kills: int, frames: int, rng: random.Random, shape=(72, 104),
              log=print, wait_choices=(0, 1, 1, 2), max_delay: float = 0.4, methods: str = "da,ddcv",
              in_process_ref_and_final: bool = False) -> dict:
    """Reference run, then ``kills`` SIGKILLs at random moments with restarts, then a comparison.

    The killed runs are always subprocesses; with ``in_process_ref_and_final`` the reference run and
    the final restart call ``confbench.cli.main`` with the same arguments in this process (faster, for
    the tests)."""
    from synth import make_folder_dataset

    def run_to_end(argv):
        if in_process_ref_and_final:
            rc, _, err, exc = _cli(argv[3:])
            if exc:
                raise RuntimeError(exc)
            return subprocess.CompletedProcess(argv, rc, "", err)
        return subprocess.run(argv, env=_env(), capture_output=True, text=True)

    data = make_folder_dataset(tmp / "data", n=frames, shape=shape, seed=5)
    ref = tmp / "ref"
    t0 = time.perf_counter()
    r = run_to_end(run_command(data, ref, methods))
    ref_wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"reference run failed: {r.stderr[-2000:]}")
    total = len(_task_files(ref))
    out = tmp / "killed"
    cycles, attempts = [], 0
    while len([c for c in cycles if c["killed"]]) < kills and attempts < kills * 3 + 5:
        attempts += 1
        before = _task_files(out)
        wait_new = rng.choice(list(wait_choices))
        delay = rng.uniform(0.0, max_delay)
        p = subprocess.Popen(run_command(data, out, methods), env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
        t0 = time.perf_counter()
        while p.poll() is None and len(_task_files(out)) < len(before) + wait_new:
            time.sleep(0.01)
        if p.poll() is None:
            time.sleep(delay)
        killed = p.poll() is None
        if killed:
            os.kill(p.pid, signal.SIGKILL)
        stdout, stderr = p.communicate()
        after = _task_files(out)
        resumed = [l for l in stderr.splitlines() if l.startswith("resuming:")]
        rewritten = [k for k, h in before.items() if after.get(k) not in (None, h)]
        cycles.append({"attempt": attempts, "killed": killed, "rc": p.returncode,
                       "seconds_until_kill": round(time.perf_counter() - t0, 2),
                       "waited_for_new_tasks": wait_new, "extra_delay_s": round(delay, 3),
                       "tasks_before": len(before), "tasks_after": len(after),
                       "new_tasks_written": len(set(after) - set(before)),
                       "finished_tasks_recomputed": len(rewritten), "tmp_files_left": _tmp_files(out),
                       "resume_line": resumed[0] if resumed else ""})
        if log:
            log(f"  kill cycle {attempts}: {'SIGKILL' if killed else 'finished before the kill'} after "
                f"{cycles[-1]['seconds_until_kill']} s; tasks {len(before)} -> {len(after)} of {total}")
        if not killed:
            # every task finished before the kill landed: start this cycle again on an empty
            # folder, killing sooner (never give up with fewer kills than asked for)
            import shutil

            shutil.rmtree(out, ignore_errors=True)
            max_delay /= 4
            wait_choices = tuple(min(w, 1) for w in wait_choices)
    # the final, uninterrupted restart
    before = _task_files(out)
    t0 = time.perf_counter()
    r = run_to_end(run_command(data, out, methods))
    after = _task_files(out)
    resumed = [l for l in r.stderr.splitlines() if l.startswith("resuming:")]
    final = {"rc": r.returncode, "seconds": round(time.perf_counter() - t0, 2), "tasks_before": len(before),
             "tasks_recomputed": len(set(after) - set(before)),
             "finished_tasks_recomputed": len([k for k, h in before.items() if after.get(k) != h]),
             "resume_line": resumed[0] if resumed else "", "stderr_tail": r.stderr[-500:] if r.returncode else ""}
    cmp = compare_folders(ref, out) if r.returncode == 0 else {"error": r.stderr[-2000:]}
    return {"frames": frames, "inputs": 2, "tasks": total, "shape": list(shape), "ref_wall_s": round(ref_wall, 2),
            "kills": sum(c["killed"] for c in cycles), "cycles": cycles, "final": final, "compare": cmp,
            "command": " ".join(run_command(Path("<data>"), Path("<out>"), methods)[3:]),
            "methods": methods, "max_delay": max_delay}


# =============================================================================== bad inputs


def _write_preds(data: Path, dst: Path, n: int, noise=0.5):
    from confbench.io import read_disparity, write_disparity

    dst.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        gt = read_disparity(data / "gt" / f"f{i:03d}.pfm")
        rng = np.random.default_rng(i)
        write_disparity(dst / f"f{i:03d}.pfm", np.where(np.isfinite(gt), gt + rng.normal(0, noise, gt.shape), np.nan))
    return dst


def build_bad_inputs(tmp: Path, n: int = 3, shape=(72, 104)) -> List[dict]:
    """Generate the scenario files; returns scenarios (name, argv, expectation)."""
    import cv2

    from confbench.io import read_disparity, write_disparity, write_pfm
    from confbench.reldepth.simulated import fill_nearest
    from synth import make_folder_dataset

    ds = make_folder_dataset(tmp / "ds", n=n, shape=shape, seed=7)
    good = _write_preds(ds, tmp / "pred_good", n)

    def variant(name, edit):
        d = tmp / name
        shutil.copytree(good, d)
        edit(d)
        return d

    wrongres = variant("pred_wrongres", lambda d: write_disparity(d / "f001.pfm", read_disparity(good / "f001.pfm")[::2, ::2]))

    def trunc(d):
        (d / "f001.pfm").unlink()
        write_disparity(d / "f001.png", read_disparity(good / "f001.pfm"))
        b = (d / "f001.png").read_bytes()
        (d / "f001.png").write_bytes(b[: len(b) // 2])

    truncpng = variant("pred_truncpng", trunc)
    nanpred = variant("pred_nan", lambda d: write_pfm(d / "f001.pfm", np.full(shape, np.nan, np.float32)))

    def cmap(d):
        (d / "f001.pfm").unlink()
        x = read_disparity(good / "f001.pfm")
        u8 = np.nan_to_num(x / np.nanmax(x) * 255).astype(np.uint8)
        cv2.imwrite(str(d / "f001.png"), cv2.applyColorMap(u8, cv2.COLORMAP_JET))

    cmapd = variant("pred_colourmap", cmap)

    def raft(d):
        for i in range(n):
            (d / f"f{i:03d}.pfm").unlink()
            np.save(d / f"f{i:03d}.npy", -np.nan_to_num(read_disparity(good / f"f{i:03d}.pfm")))

    raftd = variant("pred_raft", raft)
    missing = variant("pred_missing", lambda d: (d / "f001.pfm").unlink())
    emptygt = make_folder_dataset(tmp / "ds_emptygt", n=n, shape=shape, seed=7)
    write_pfm(emptygt / "gt" / "f001.pfm", np.zeros(shape, np.float32))
    noright = make_folder_dataset(tmp / "ds_noright", n=n, shape=shape, seed=7)
    (noright / "right" / "f001.png").unlink()
    truncgt = make_folder_dataset(tmp / "ds_truncgt", n=n, shape=shape, seed=7)
    b = (truncgt / "gt" / "f001.pfm").read_bytes()
    (truncgt / "gt" / "f001.pfm").write_bytes(b[: len(b) * 2 // 3])
    # priors: 'depth' = 1 / disparity (larger = farther) and the correct 'closer' = disparity-like
    for pname, fn in (("prior_depth", lambda g: 10.0 / g), ("prior_closer", lambda g: g)):
        q = tmp / pname
        q.mkdir()
        for i in range(n):
            gt = read_disparity(ds / "gt" / f"f{i:03d}.pfm")
            g = fill_nearest(np.nan_to_num(gt), np.isfinite(gt))
            np.save(q / f"f{i:03d}.npy", fn(np.maximum(g, 0.5)).astype(np.float32))
    cfgs = {
        "typo_top": 'protocl = "default"\n',
        "typo_timing": '[timing]\nrepeat = 3\n',
        "typo_dataset": None,
        "typo_method": 'methods = [{name = "da", parms = {}}]\n',
        "typo_reldepth": 'methods = ["ddcv"]\nreldepth = {type = "simulated", strenght = 0.3}\n',
        "typo_input": None,
    }
    for k, head in cfgs.items():
        ds_block = f'[[datasets]]\nname = "folder"\n{"rot" if k == "typo_dataset" else "root"} = "{ds}"\n'
        inp = '[[inputs]]\nname = "sgbm"\n' if k != "typo_input" else \
            f'[[inputs]]\nname = "net"\ntype = "files"\nroot = "{good}"\nfromat = "pfm"\n'
        text = (head or "") + ('methods = ["da"]\n' if "methods" not in (head or "") else "") + \
            ('reldepth = "none"\n' if "reldepth" not in (head or "") else "") + ds_block + inp
        # keep [timing] last so its keys are not swallowed by a later table
        if k == "typo_timing":
            text = 'methods = ["da"]\nreldepth = "none"\n' + ds_block + inp + head
        (tmp / f"{k}.toml").write_text(text)
    corrupt_out = tmp / "out_corrupt_runjson"
    corrupt_out.mkdir()
    (corrupt_out / "run.json").write_text('{"fingerprint": "abc", "sta')

    base = ["run", "--dataset", "folder", "--root", str(ds), "--methods", "da", "--reldepth", "none",
            "--no-plots", "--quiet"]

    def pred(d, *extra):
        return base + ["--inputs", "", "--pred", f"net={d}", *extra]

    S = [
        ("wrong-resolution prediction (half the frame's size)", pred(wrongres), "error", "f001.pfm"),
        ("wrong-resolution prediction, with --skip-missing", pred(wrongres, "--skip-missing"), "skip", "f001.pfm"),
        ("half-written (truncated) PNG prediction", pred(truncpng), "error", "f001.png"),
        ("NaN-filled prediction map", pred(nanpred), "error", "f001.pfm"),
        ("colour-mapped PNG given as disparity", pred(cmapd), "error", "f001.png"),
        ("RAFT-style negative disparity (.npy)", pred(raftd), "error", "f000.npy"),
        ("RAFT-style negative disparity, with --negate", pred(raftd, "--negate"), "ok", None),
        ("missing frame in a prediction folder", pred(missing), "error", "f001"),
        ("missing frame in a prediction folder, with --skip-missing", pred(missing, "--skip-missing"), "skip", "f001"),
        ("prediction folder does not exist", pred(tmp / "no_such_dir"), "error", "no_such_dir"),
        ("empty GT (all-invalid GT of one frame)", ["run", "--dataset", "folder", "--root", str(emptygt),
         "--inputs", "sgbm", "--methods", "da", "--reldepth", "none", "--no-plots", "--quiet"], "skip", "f001"),
        ("truncated GT file in the dataset", ["run", "--dataset", "folder", "--root", str(truncgt),
         "--inputs", "sgbm", "--methods", "da", "--reldepth", "none", "--no-plots", "--quiet"], "error", "f001.pfm"),
        ("missing right image: datasets check", ["datasets", "check", "--dataset", "folder", "--root", str(noright)],
         "error", "right/f001.png"),
        ("missing right image: run", ["run", "--dataset", "folder", "--root", str(noright), "--inputs", "sgbm",
         "--methods", "da", "--reldepth", "none", "--no-plots", "--quiet"], "error", "right/f001.png"),
        ("missing right image: run --skip-missing", ["run", "--dataset", "folder", "--root", str(noright),
         "--inputs", "sgbm", "--methods", "da", "--reldepth", "none", "--no-plots", "--quiet", "--skip-missing"],
         "skip", "right/f001.png"),
        ("depth-like prior (larger = farther) declared as closer", ["run", "--dataset", "folder", "--root", str(ds),
         "--inputs", "sgbm", "--methods", "da,ddcv", "--reldepth", f"files:{tmp / 'prior_depth'}", "--no-plots",
         "--quiet"], "warn", "anti-correlated"),
        ("the same prior with --reldepth-orientation farther", ["run", "--dataset", "folder", "--root", str(ds),
         "--inputs", "sgbm", "--methods", "da,ddcv", "--reldepth", f"files:{tmp / 'prior_depth'}",
         "--reldepth-orientation", "farther", "--no-plots", "--quiet"], "ok", None),
        ("a correctly oriented prior (reference)", ["run", "--dataset", "folder", "--root", str(ds),
         "--inputs", "sgbm", "--methods", "da,ddcv", "--reldepth", f"files:{tmp / 'prior_closer'}", "--no-plots",
         "--quiet"], "ok", None),
        ("unknown method name (ddvc)", base[:5] + ["--inputs", "sgbm", "--methods", "da,ddvc", "--reldepth", "none",
                                                   "--no-plots", "--quiet"], "error", "ddvc"),
        ("config: typo'd top-level key (protocl)", ["run", "--config", str(tmp / "typo_top.toml")], "error", "protocl"),
        ("config: typo'd [timing] key (repeat)", ["run", "--config", str(tmp / "typo_timing.toml")], "error", "repeat"),
        ("config: typo'd dataset key (rot)", ["run", "--config", str(tmp / "typo_dataset.toml")], "error", "rot"),
        ("config: typo'd method key (parms)", ["run", "--config", str(tmp / "typo_method.toml")], "error", "parms"),
        ("config: typo'd input key (fromat)", ["run", "--config", str(tmp / "typo_input.toml")], "error", "fromat"),
        ("config: typo'd relative-depth key (strenght)", ["run", "--config", str(tmp / "typo_reldepth.toml")],
         "error", "strenght"),
        # results are keyed on the data each task read: another config in the same folder reuses what
        # applies and computes the rest; a corrupt run.json is rebuilt from the task files
        ("results folder from another config (--out reused)", None, "ok", None),
        ("results folder with a corrupt run.json", base + ["--inputs", "sgbm", "--out", str(corrupt_out)],
         "ok", None),
    ]
    out = []
    for i, (name, argv, expect, needle) in enumerate(S):
        o = tmp / f"out{i}"
        if argv is None:  # run once with one config, then again with another into the same folder
            first = base + ["--inputs", "sgbm", "--out", str(tmp / "out_shared")]
            argv = base[:5] + ["--inputs", "sgbm", "--methods", "mdd", "--reldepth", "none", "--no-plots",
                               "--quiet", "--out", str(tmp / "out_shared")]
            out.append({"name": name, "argv": argv, "setup": first, "expect": expect, "needle": needle})
            continue
        if argv[0] == "run" and "--out" not in argv and "--config" not in argv:
            argv = argv + ["--out", str(o)]
        if "--config" in argv:
            argv = argv + ["--out", str(o), "--quiet", "--no-plots"]
        out.append({"name": name, "argv": argv, "expect": expect, "needle": needle})
    return out


def _summary_auc(out_dir: Path, method: str) -> Optional[float]:
    try:
        import pandas as pd

        sm = pd.read_csv(out_dir / "summary.csv")
        return float(sm.set_index("method").loc[method, "auc"])
    except Exception:
        return None


def run_scenario(sc: dict, subprocess_cli: bool) -> dict:
    """Run one scenario through the CLI; the rc and the line that tells the user what happened."""
    def call(argv):
        if subprocess_cli:
            r = subprocess.run([sys.executable, "-m", "confbench.cli", *argv], env=_env(), capture_output=True,
                               text=True)
            tb = "Traceback (most recent call last)" in r.stderr
            return r.returncode, r.stdout, r.stderr, ("traceback" if tb else None)
        return _cli(argv)

    if sc.get("setup"):
        call(sc["setup"])
    rc, out, err, exc = call(sc["argv"])
    lines = [l.strip() for l in (err + "\n" + out).splitlines() if l.strip()]
    errl = [l for l in lines if l.startswith("confbench: error:")]
    warn = [l for l in lines if l.startswith("confbench: WARNING:")]
    skip = [l for l in lines if ": skipped: " in l or ": empty: " in l or l.startswith("skipped incomplete frame")
            or l.startswith("problem:") or l.startswith("not run:")]
    if errl:
        msg = errl[0]
    elif warn:
        msg = warn[0]
    elif skip:
        msg = skip[0]
    else:
        msg = ""
    res = {"name": sc["name"], "rc": rc, "message": msg, "n_skip_lines": len(skip), "expect": sc["expect"],
           "escaped": exc, "argv": sc["argv"]}
    if "--out" in sc["argv"]:
        o = Path(sc["argv"][sc["argv"].index("--out") + 1])
        res["ddcv_auc"] = _summary_auc(o, "ddcv")
        res["da_auc"] = _summary_auc(o, "da")
    exp, needle = sc["expect"], sc["needle"]
    if exp == "error":
        good = rc == 1 and bool(errl or skip) and len(errl) <= 1 and (needle is None or needle in msg)
    elif exp == "skip":
        good = rc == 0 and bool(skip) and (needle is None or needle in msg)
    elif exp == "warn":
        good = rc == 0 and bool(warn) and needle in msg
    else:
        good = rc == 0 and not errl
    res["as_expected"] = bool(good and exc is None)
    return res


# =============================================================================== report


def _pct(a, b):
    return f"{100.0 * a / b:.1f}%" if b else "-"


def _md_escape(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def _shorten(msg: str, tmp: str, limit: int = 330) -> str:
    msg = msg.replace(tmp + "/", "").replace(tmp, "")
    return msg if len(msg) <= limit else msg[: limit - 1] + "…"


def write_report(res: dict, out: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    fz, dz, kt, bi = res["fuzz_readers"], res["fuzz_datasets"], res["kill"], res["bad_inputs"]
    L = ["# confbench reliability evidence", "",
         f"- Command: `{res.get('command') or 'python benchmarks/reliability.py' + (' --quick' if res['quick'] else '')}`",
         f"- Commit: confbench git {res['git']}",
         f"- Date: {res['date']}",
         f"- Machine: {res['machine']}",
         f"- Total time: {res['seconds']:.0f} s", "",
         "Raw outcomes: `fuzz_cases.csv.gz` (one row per fuzzed file or tree: reader, seed, mutations, outcome, "
         "message), `outcomes.json` (counts, every kill cycle, every scenario, every tree that passed the check or "
         "was also run, every non-confbench outcome). Reproduce with the command above (`--quick`: a small "
         "sample; `--seed N`: other random cases).", ""]
    n_r, n_d = len(fz), len(dz)
    L += ["## 1. Fuzzing", "",
          f"**N = {n_r + n_d} fuzz cases**: {n_r} mutated files through {len(set(c['reader'] for c in fz))} readers "
          f"and {n_d} mutated dataset trees through `confbench datasets check` "
          f"({sum(1 for c in dz if 'run_rc' in c)} of them also through `confbench run`). Seed {res['seed']}.", "",
          "Outcomes: **error** = a confbench error (ConfbenchError subclass) was raised; **ok** = a successful read "
          "whose dtype, shape and value conventions were verified (disparity float32 (H, W) with NaN or > 0 only; "
          "images uint8 (H, W, 3); masks bool (H, W); priors/confidences float32 (H, W) with no ±inf); "
          "**other** = any other exception, a crash, or a read breaking those conventions — must be 0.", ""]
    tot = Counter(c["outcome"] for c in fz)
    L += ["| reader | files | error | ok | other | errors naming the file |", "|---|---|---|---|---|---|"]
    by = defaultdict(list)
    for c in fz:
        by[c["reader"]].append(c)
    for name, cs in by.items():
        k = Counter(c["outcome"] for c in cs)
        ne = sum(1 for c in cs if c["outcome"] == "error")
        nf = sum(1 for c in cs if c["outcome"] == "error" and c["names_file"])
        L.append(f"| `{name}` | {len(cs)} | {k['error']} | {k['ok']} | **{k['other']}** | {_pct(nf, ne)} |")
    ne = tot["error"]
    nf = sum(1 for c in fz if c["outcome"] == "error" and c["names_file"])
    L.append(f"| **all readers** | **{n_r}** | {tot['error']} | {tot['ok']} | **{tot['other']}** | {_pct(nf, ne)} |")
    L += ["", "Outcome by mutation (a case may combine several; `swap` = another format's file under this name, "
          "`none` = the unmutated seed):", "", "| mutation | files | error | ok | other |", "|---|---|---|---|---|"]
    bym = defaultdict(Counter)
    for c in fz:
        for m in set(c["mutations"].split("+")):
            bym[m][c["outcome"]] += 1
    for m in sorted(bym):
        k = bym[m]
        L.append(f"| {m} | {sum(k.values())} | {k['error']} | {k['ok']} | **{k['other']}** |")
    errtypes = Counter(c["detail"].split(":", 1)[0] for c in fz if c["outcome"] == "error")
    L += ["", "Error types raised: " + ", ".join(f"{k} {v}" for k, v in errtypes.most_common()) + ".", ""]
    others = [c for c in fz if c["outcome"] == "other"]
    if others:
        L += ["Non-confbench outcomes (bugs):", ""] + [f"- `{c['reader']}` on {c['seed']} + {c['mutations']}: "
                                                       f"{_md_escape(c['detail'])}" for c in others[:20]] + [""]
    L += ["### Dataset trees through `confbench datasets check`", "",
          "Each tree (kitti2015: 3 frames, middlebury MiddEval3 trainingQ: 2 scenes, folder: 3 frames; 24x40 px) "
          "got 1-3 damaging operations (truncate, zero, garbage, delete, swap two files, re-encode at a wrong "
          "size, empty, flip bytes, header bytes, a folder in place of a file, delete a folder, stray file, "
          "rename, edit a text line of calib.txt / confbench-dataset.toml). **error** = exit 1 with the problems "
          "listed or a one-line error; **ok** = exit 0 'layout OK' *and* every frame then loads with consistent "
          "dtypes and sizes (verified independently); **other** = an exception escaping the CLI, another exit "
          "code, or 'layout OK' for a tree whose frames do not load.", "",
          "| dataset | trees | error (problems reported) | ok (verified loadable) | other | run: exit 0 / 1 / other |",
          "|---|---|---|---|---|---|"]
    byd = defaultdict(list)
    for c in dz:
        byd[c["dataset"]].append(c)
    for name, cs in list(byd.items()) + [("**all**", dz)]:
        k = Counter(c["outcome"] for c in cs)
        rk = Counter(c.get("run_outcome") for c in cs if "run_rc" in c)
        L.append(f"| {name} | {len(cs)} | {k['error']} | {k['ok']} | **{k['other']}** | "
                 f"{rk['ok']} / {rk['error']} / **{rk['other']}** |")
    bydo = defaultdict(Counter)
    for c in dz:
        for op in set(m.split(" ", 1)[0] for m in c["mutations"].split("; ") if m):
            bydo[op][c["outcome"]] += 1
    L += ["", "By operation: " + "; ".join(f"{op} {sum(k.values())} ({k['error']} error, {k['ok']} ok, "
                                            f"{k['other']} other)" for op, k in sorted(bydo.items())) + ".", ""]
    dothers = [c for c in dz if c["outcome"] == "other" or c.get("run_outcome") == "other"]
    if dothers:
        L += ["Non-confbench outcomes on trees (bugs):", ""] + [
            f"- {c['dataset']} [{_md_escape(c['mutations'])}]: {_md_escape(c.get('detail', ''))} "
            f"{_md_escape(c.get('run_detail', '') if c.get('run_outcome') == 'other' else '')}" for c in dothers[:20]] + [""]
    ex = [c for c in dz if c["outcome"] == "error"][:6]
    L += ["Examples of what `datasets check` reported:", ""] + [
        f"- {c['dataset']} [{_md_escape(_shorten(c['mutations'], res['tmp']))}] → "
        f"{_md_escape(_shorten(c['detail'], res['tmp'], 220))}" for c in ex] + [""]

    # kill -9
    cmp_ = kt.get("compare", {})
    L += ["## 2. kill -9 in the middle of a run", "",
          f"`confbench {kt['command']}` on a generated `folder` dataset of {kt['frames']} frames "
          f"({kt['shape'][0]}x{kt['shape'][1]}) x {kt['inputs']} inputs = **{kt['tasks']} tasks**; the uninterrupted "
          f"reference run took {kt['ref_wall_s']} s. Each cycle starts the same command as a subprocess, waits for "
          f"0-2 newly written task files plus a random 0-{kt.get('max_delay', 0.4)} s, sends **SIGKILL**, and restarts; a final restart "
          "runs to completion.", "",
          "| cycle | SIGKILL after (s) | tasks on disk before → after | new tasks written | finished tasks recomputed | "
          "leftover .tmp files | confbench said |", "|---|---|---|---|---|---|---|"]
    for c in kt["cycles"]:
        L.append(f"| {c['attempt']} | {c['seconds_until_kill'] if c['killed'] else 'not killed (finished)'} | "
                 f"{c['tasks_before']} → {c['tasks_after']} | {c['new_tasks_written']} | "
                 f"{c['finished_tasks_recomputed']} | {c['tmp_files_left']} | {_md_escape(_shorten(c['resume_line'], res['tmp']) or '-')} |")
    f = kt["final"]
    L.append(f"| final | (runs to the end, exit {f['rc']}, {f['seconds']} s) | {f['tasks_before']} → {kt['tasks']} | "
             f"{f['tasks_recomputed']} | {f['finished_tasks_recomputed']} | - | {_md_escape(_shorten(f['resume_line'], res['tmp']) or '-')} |")
    if "error" in cmp_:
        L += ["", f"**The final restart failed**: {_md_escape(cmp_['error'][-500:])}", ""]
    else:
        lost = cmp_["rows_lost"] + cmp_["rows_differing"] + len(cmp_["unreadable"])
        L += ["", f"**{kt['kills']} kills. Results lost or corrupt: {lost}** — per_frame.csv rows missing "
              f"{cmp_['rows_lost']} (of {cmp_['rows_ref']}), rows differing from the reference apart from the "
              f"time columns {cmp_['rows_differing']}, extra rows {cmp_['rows_extra']}, unreadable task files "
              f"{len(cmp_['unreadable'])}; summary.csv identical (time column aside): {cmp_['summary_equal']}; "
              f"curves.npz identical: {cmp_['curves_equal']}; task files {cmp_['task_files']} of "
              f"{cmp_['task_files_ref']}; run.json status `{cmp_['status']}`. A kill that hits an atomic write "
              f"mid-way leaves a temporary file (column `leftover .tmp files`): it is never read (resume and "
              f"summarize only read `*.json`/`*.npz` written by `os.replace`) and the next run removes it; left in "
              f"the final folder: {len(cmp_['tmp_files_left'])} ({', '.join(cmp_['tmp_files_left'][:4]) or 'none'}). "
              f"Finished tasks recomputed after a "
              f"restart: {sum(c['finished_tasks_recomputed'] for c in kt['cycles']) + f['finished_tasks_recomputed']}"
              " (only the task in flight at each kill is redone).", ""]

    # bad inputs
    L += ["## 3. Bad inputs a user will really have", "",
          f"Each scenario runs the real CLI ({'in-process `confbench.cli.main`' if res['quick'] else 'a `python -m confbench.cli` subprocess'}) on a generated "
          "`folder` dataset (3 frames, 72x104) with predictions = GT + noise; `message` is the line the user sees "
          "(the `confbench: error:` line, else the warning or the counted-skip line). Paths are shown relative to "
          "the temp folder.", "",
          "| scenario | exit | what confbench said | as expected |", "|---|---|---|---|"]
    for r in bi:
        extra = ""
        if r.get("ddcv_auc") is not None:
            extra = f" (ddcv AUC {r['ddcv_auc']:.2f}, da {r['da_auc']:.2f})"
        L.append(f"| {r['name']} | {r['rc']} | {_md_escape(_shorten(r['message'], res['tmp']) or '(no message: ran normally)')}"
                 f"{extra} | {'yes' if r['as_expected'] else '**NO**'} |")
    L += ["", "Notes:", "",
          "- A (frame, input) task that cannot be evaluated at all (prediction missing, wrong size, unreadable, "
          "no valid pixel; GT unreadable) is recorded as a counted skip in per_frame.csv and the results folder "
          "is complete; without `--skip-missing` the CLI then exits 1 with one `confbench: error:` line naming the "
          "first such file, with `--skip-missing` it exits 0 and lists every skip.",
          "- An all-invalid GT frame is not an input mistake: it is an `empty` counted skip (exit 0).",
          "- Prior orientation: confbench cannot know what a prior file holds; it now measures the Spearman rank "
          "correlation of the prior with the input disparity on the pixels where both are valid and, when it is "
          "negative, records a warning in the task meta and run.json (`warnings`) and prints it. It is a warning, "
          "not an error; DDCV still runs with the prior as declared. On these small generated frames the damage "
          "of a reversed prior is modest (compare the ddcv AUCs in the three prior rows): a wrong orientation is "
          "easy to miss from the tables alone, which is why the check exists.",
          "- A typo in a `[reldepth]`/`reldepth = {...}` table used to leave every prior-guided method 'not run' "
          "with exit 0; the prior is now built once before any work when some method needs it, so a bad key or a "
          "missing prior folder is a ConfigError (exit 1).", ""]
    text = "\n".join(L) + "\n"
    (out / "README.md").write_text(text)
    return out / "README.md"


def _short_detail(detail: str, tmp: str) -> str:
    """The error message without the temp folder and the case file name, cut to 90 characters."""
    import re

    d = re.sub(r"\S*case\d+\.\w+: ", "", detail.replace(tmp + "/", ""))
    return d[:90]


def _isa() -> str:
    """The vector instruction sets of this CPU (from /proc/cpuinfo) and LLVM's name for it."""
    flags = set()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("flags"):
                    flags = set(line.split(":", 1)[1].split())
                    break
    except OSError:
        pass
    have = [name for name, flag in (("AVX2", "avx2"), ("FMA", "fma"), ("AVX-512F", "avx512f"), ("AVX-512BW", "avx512bw"),
                                    ("AVX-512VL", "avx512vl"), ("AVX-512 VNNI", "avx512_vnni"), ("AMX", "amx_tile"))
            if flag in flags]
    try:
        from confbench.methods.ddcv import jit

        llvm = f"LLVM host CPU {jit.host_cpu()[0]}; "
    except Exception:
        llvm = ""
    return f"{platform.machine()}, {llvm}{', '.join(have) or 'no AVX2'}"


def _machine() -> str:
    try:
        from confbench.timing import machine_info

        cpu = machine_info().get("cpu") or platform.processor()
    except Exception:
        cpu = platform.processor()
    return (f"{cpu} ({_isa()}), {os.cpu_count()} cores, {platform.system()}, "
            f"Python {platform.python_version()}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sample (under a minute)")
    ap.add_argument("--out", default=str(ROOT / "results" / "reliability"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--files", type=int, default=None, help="fuzzed files (default 6000, quick 520)")
    ap.add_argument("--trees", type=int, default=None, help="fuzzed dataset trees (default 450, quick 45)")
    ap.add_argument("--kills", type=int, default=None, help="SIGKILLs (default 6, quick 2)")
    a = ap.parse_args(argv)
    n_files = a.files or (520 if a.quick else 6000)
    n_trees = a.trees or (45 if a.quick else 450)
    n_run = 6 if a.quick else 40
    kills = a.kills or (2 if a.quick else 6)
    rng = random.Random(a.seed)
    t_start = time.perf_counter()
    import warnings

    warnings.simplefilter("ignore")
    from confbench.run import git_revision

    git = git_revision()  # the commit the run starts on (the README names it)

    with tempfile.TemporaryDirectory(prefix="confbench-reliability-") as td:
        tmp = Path(td)
        print(f"fuzzing {n_files} files through the readers ...", file=sys.stderr)
        t0 = time.perf_counter()
        with quiet_fd2():
            fz = fuzz_readers(n_files, rng, tmp / "fuzz" / "files")
        print(f"  {Counter(c['outcome'] for c in fz)} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        print(f"fuzzing {n_trees} dataset trees ...", file=sys.stderr)
        t0 = time.perf_counter()
        with quiet_fd2():
            dz = fuzz_datasets(n_trees, n_run, rng, tmp / "fuzz" / "trees")
        print(f"  {Counter(c['outcome'] for c in dz)} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        print(f"kill -9 test ({kills} kills) ...", file=sys.stderr)
        t0 = time.perf_counter()
        kt = kill_test(tmp / "kill", kills, frames=8 if a.quick else 12, rng=rng,
                       shape=(144, 208) if a.quick else (192, 288), max_delay=1.0,
                       log=lambda s: print(s, file=sys.stderr))
        print(f"  done in {time.perf_counter() - t0:.1f} s: {kt['compare']}", file=sys.stderr)
        print("bad-input scenarios ...", file=sys.stderr)
        t0 = time.perf_counter()
        scen = build_bad_inputs(tmp / "bad")
        bi = [run_scenario(s, subprocess_cli=not a.quick) for s in scen]
        print(f"  {sum(r['as_expected'] for r in bi)} of {len(bi)} as expected in {time.perf_counter() - t0:.1f} s",
              file=sys.stderr)
        res = {"quick": a.quick, "seed": a.seed, "date": time.strftime("%Y-%m-%d %H:%M %Z"), "machine": _machine(),
               "command": " ".join(["python benchmarks/reliability.py"] + list(argv if argv is not None else sys.argv[1:])),
               "git": git, "seconds": time.perf_counter() - t_start, "tmp": str(tmp),
               "fuzz_readers": fz, "fuzz_datasets": dz, "kill": kt, "bad_inputs": bi}
        out = Path(a.out)
        readme = write_report(res, out)
        crashers = tmp / "fuzz" / "crashers"
        if crashers.is_dir():  # keep the inputs that broke a reader, for the bug report
            shutil.copytree(crashers, out / "crashers", dirs_exist_ok=True)
    slim = dict(res)
    slim["fuzz_readers_counts"] = {k: dict(Counter(c["outcome"] for c in fz if c["reader"] == k))
                                   for k in dict.fromkeys(c["reader"] for c in fz)}
    slim["fuzz_readers"] = [c for c in fz if c["outcome"] == "other"]  # every case is in fuzz_cases.csv.gz
    slim["fuzz_mutations_counts"] = {m: dict(Counter(c["outcome"] for c in fz if m in c["mutations"].split("+")))
                                     for m in sorted({m for c in fz for m in c["mutations"].split("+")})}
    slim["fuzz_datasets_counts"] = {k: dict(Counter(c["outcome"] for c in dz if c["dataset"] == k)) for k in TREES}
    slim["fuzz_datasets"] = [c for c in dz if c["outcome"] != "error" or "run_rc" in c]  # the rest: fuzz_cases.csv.gz
    for r in slim["bad_inputs"]:
        r["argv"] = [x.replace(res["tmp"], "<tmp>") for x in r["argv"]]
    text = json.dumps(slim, indent=1, default=str).replace(res["tmp"], "<tmp>")
    text = re.sub(r"/tmp/confbench-reli[A-Za-z0-9_-]*", "<tmp>", text)  # also in truncated messages
    (out / "outcomes.json").write_text(text + "\n")
    import gzip

    with gzip.GzipFile(out / "fuzz_cases.csv.gz", "wb", mtime=0) as gz, \
            io.TextIOWrapper(gz, encoding="utf-8", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["kind", "i", "reader_or_dataset", "suffix", "seed", "mutations", "bytes", "outcome", "detail"])
        for c in fz:
            w.writerow(["file", c["i"], c["reader"], c["suffix"], c["seed"], c["mutations"], c["bytes"], c["outcome"],
                        _short_detail(c["detail"], res["tmp"])])
        for c in dz:
            w.writerow(["tree", c["i"], c["dataset"], "", "", c["mutations"].replace(res["tmp"] + "/", ""),
                        "", c["outcome"], _short_detail(str(c.get("detail", "")), res["tmp"])])
    bad = (sum(c["outcome"] == "other" for c in fz) + sum(c["outcome"] == "other" for c in dz) +
           sum(c.get("run_outcome") == "other" for c in dz))
    cmp_ = kt.get("compare", {})
    lost = ("error" in cmp_) or cmp_.get("rows_lost", 1) + cmp_.get("rows_differing", 1) + len(cmp_.get("unreadable", [1]))
    unexpected = sum(not r["as_expected"] for r in bi)
    print(f"wrote {readme}: fuzz 'other' outcomes {bad}, kill-test results lost/corrupt {lost}, "
          f"bad-input scenarios not as expected {unexpected}", file=sys.stderr)
    return 0 if not (bad or lost or unexpected) else 1


if __name__ == "__main__":
    raise SystemExit(main())
