"""File readers and writers.

Every reader raises :class:`~confbench.errors.FormatError` (naming the file
and the problem) for anything it cannot decode; no other exception escapes
for bad bytes. Writers are atomic: they write a temporary file next to the
target and ``os.replace`` it.

Modules: :mod:`.pfm` (PFM), :mod:`.png` (KITTI uint16 and scaled integer
PNG/TIFF), :mod:`.arrays` (npy/npz/float TIFF), :mod:`.images` (RGB images),
:mod:`.masks` (bool masks), :mod:`.disparity` (format dispatch + disparity
conventions), :mod:`.files` (whole-file reads, atomic writes, scale checks),
:mod:`.checkpoint` (the one loader of torch files: nothing in them runs unless trusted) and
:mod:`.torchfile` (its torch-free, allow-listed reader); these two are imported where used.
"""
from __future__ import annotations

from .files import atomic_write_bytes, positive_scale, read_bytes  # noqa: F401
from .pfm import read_pfm, write_pfm  # noqa: E402
from .png import read_kitti_png, read_scaled_png, write_kitti_png  # noqa: E402
from .arrays import read_array, read_npy, read_npz, read_tiff  # noqa: E402
from .images import image_size, read_image  # noqa: E402
from .masks import read_mask  # noqa: E402
from .disparity import read_disparity, write_disparity  # noqa: E402

__all__ = ["atomic_write_bytes", "read_bytes", "read_pfm", "write_pfm", "read_kitti_png",
           "read_scaled_png", "write_kitti_png", "read_array", "read_npy", "read_npz", "read_tiff",
           "image_size", "read_image", "read_mask", "read_disparity", "write_disparity"]
