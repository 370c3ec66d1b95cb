"""Files written by ``torch.save`` (``.pth``, ``.pt``, ``.tar``), read without torch and without running code.

Two containers:

* zip (torch >= 1.6, the default): ``<archive>/data.pkl`` (the object) and one member
  ``<archive>/data/<key>`` per storage; the byte order in ``<archive>/byteorder`` (little when
  the member is absent);
* legacy (torch < 1.6, or ``_use_new_zipfile_serialization=False``): five pickles back to back
  (magic number, protocol version, system info, the object, the list of storage keys), then
  each storage in that order as an int64 element count followed by its raw bytes.

Every pickle is read by :class:`_Unpickler`, whose ``find_class`` resolves only the names the
tensor layouts use (:data:`ALLOWED`: ``collections.OrderedDict``, ``torch._utils``'s tensor and
parameter rebuild functions, the typed storage classes), each mapped to a stand-in defined here.
Any other global (``os.system``, ``builtins.eval``, ``io.open``, a class with a ``__reduce__``)
raises :class:`~confbench.errors.UnsafeFileError` at the moment the unpickler meets its name,
so before anything could call it. Tensors come back as NumPy arrays (copies; offset, shape and
strides checked against their storage; bfloat16 as float32, exactly); dicts, lists, tuples,
numbers, strings and bytes as themselves. float8 tensors (no NumPy type), quantized tensors and
the storage views of torch < 0.4 are refused. Before it is unpickled each pickle is walked with
``pickletools.genops``, which builds nothing and checks every declared length against the bytes
present, so a forged length is refused instead of allocated.
"""
from __future__ import annotations

import io
import pickle
import pickletools
import zipfile
import zlib
from collections import OrderedDict
from pathlib import Path
from typing import Dict

import numpy as np

from ..errors import FormatError, UnsafeFileError
from .files import read_bytes

#: torch's typed storage classes (``torch.<Name>``) -> element type: a NumPy dtype, or "bfloat16"
STORAGE_DTYPES = {"FloatStorage": "<f4", "DoubleStorage": "<f8", "HalfStorage": "<f2", "LongStorage": "<i8",
                  "IntStorage": "<i4", "ShortStorage": "<i2", "CharStorage": "<i1", "ByteStorage": "<u1",
                  "BoolStorage": "<b1", "ComplexFloatStorage": "<c8", "ComplexDoubleStorage": "<c16",
                  "BFloat16Storage": "bfloat16"}
#: torch dtypes (``torch.<name>``) that ``_rebuild_tensor_v3`` names over an untyped storage; None:
#: no NumPy equivalent (read such a file with torch installed)
TENSOR_DTYPES = {"float32": "<f4", "float64": "<f8", "float16": "<f2", "int64": "<i8", "int32": "<i4",
                 "int16": "<i2", "int8": "<i1", "uint8": "<u1", "bool": "<b1", "complex64": "<c8",
                 "complex128": "<c16", "uint16": "<u2", "uint32": "<u4", "uint64": "<u8", "bfloat16": "bfloat16",
                 "float8_e4m3fn": None, "float8_e5m2": None, "float8_e4m3fnuz": None, "float8_e5m2fnuz": None}
LEGACY_MAGIC = 0x1950A86A20F9469CFC6C
_MAX_PICKLE = 1 << 30
LEGACY_PROTOCOL = 1001


class NeedsTorch(ValueError):
    """A tensor whose element type NumPy lacks (float8): only torch can read it."""


class _Sealed:
    """A stand-in a pickle cannot alter: its BUILD opcode (``__setstate__``) is refused."""

    __slots__ = ()

    def __setstate__(self, state):
        raise TypeError(f"a pickle tried to set the state of a {type(self).__name__}")


class _ElemType(_Sealed):
    """Stands for a torch storage class or dtype in a pickle (not callable): ``raw`` is the NumPy
    dtype of the stored bytes (bfloat16: its bits as uint16; float8: uint8), ``kind`` how they
    become values: "plain", "bfloat16" (to float32, exact) or "torch" (no NumPy equivalent)."""

    __slots__ = ("name", "raw", "kind")

    def __init__(self, name: str, spec):
        self.name = name
        self.kind = "bfloat16" if spec == "bfloat16" else "torch" if spec is None else "plain"
        self.raw = np.dtype({"bfloat16": "<u2", None: "<u1"}.get(spec, spec))


class _Storage(_Sealed):
    """One storage a pickle refers to (by key); its bytes are attached after the pickle is read."""

    __slots__ = ("key", "elem", "numel")

    def __init__(self, key: str, elem: _ElemType, numel: int):
        self.key, self.elem, self.numel = key, elem, numel


class _Tensor(_Sealed):
    """A tensor of a pickle: a view (offset, shape, strides in elements of ``elem``, by default
    the storage's element type) of one storage."""

    __slots__ = ("storage", "offset", "shape", "stride", "elem")

    def __init__(self, storage, offset, shape, stride, elem=None):
        ok = (isinstance(storage, _Storage) and isinstance(offset, int) and isinstance(shape, tuple)
              and isinstance(stride, tuple) and len(shape) == len(stride) and isinstance(elem, (_ElemType, type(None)))
              and all(isinstance(v, int) and v >= 0 for v in (offset, *shape, *stride)))
        if not ok:
            raise TypeError("a tensor's storage, offset, size, stride or dtype is malformed")
        self.storage, self.offset, self.shape, self.stride = storage, offset, shape, stride
        self.elem = elem or storage.elem

    def array(self, flat: np.ndarray) -> np.ndarray:
        """The tensor's values (a copy), after checking its last element lies inside ``flat``."""
        if self.elem.kind == "torch":
            raise NeedsTorch(f"a tensor of dtype {self.elem.name} has no NumPy equivalent; install torch to read it")
        if flat.dtype != self.elem.raw:  # an untyped (byte) storage seen as the tensor's dtype
            size = self.elem.raw.itemsize
            flat = flat.view(np.uint8)[: flat.nbytes // size * size].view(self.elem.raw)
        if 0 in self.shape:
            out = np.zeros(self.shape, flat.dtype)
        else:
            last = self.offset + sum((n - 1) * s for n, s in zip(self.shape, self.stride))
            if last >= flat.size:
                raise ValueError(f"a tensor reaches element {last} of a {flat.size}-element storage")
            out = np.array(np.lib.stride_tricks.as_strided(
                flat[self.offset:], self.shape, tuple(s * flat.itemsize for s in self.stride), writeable=False))
        return (out.astype(np.uint32) << 16).view(np.float32) if self.elem.kind == "bfloat16" else out


def _rebuild_tensor_v2(storage, storage_offset, size, stride, requires_grad=False, backward_hooks=None,
                       metadata=None):
    """Stand-in for ``torch._utils._rebuild_tensor_v2``: records the view, runs nothing."""
    return _Tensor(storage, storage_offset, size, stride)


def _rebuild_tensor_v3(storage, storage_offset, size, stride, requires_grad, backward_hooks, dtype, metadata=None):
    """Stand-in for ``torch._utils._rebuild_tensor_v3`` (an untyped storage and a dtype: uint16, float8...)."""
    return _Tensor(storage, storage_offset, size, stride, dtype)


def _rebuild_tensor(storage, storage_offset, size, stride):
    """Stand-in for ``torch._utils._rebuild_tensor`` (files of torch < 1.0): records the view."""
    return _Tensor(storage, storage_offset, size, stride)


def _rebuild_parameter(data, requires_grad=False, backward_hooks=None):
    """Stand-in for ``torch._utils._rebuild_parameter``: the parameter's tensor."""
    if not isinstance(data, _Tensor):
        raise TypeError("a parameter without a tensor")
    return data


#: (module, name) a pickle may ask for -> what it gets; anything else is refused
ALLOWED = {("collections", "OrderedDict"): OrderedDict,
           ("torch._utils", "_rebuild_tensor"): _rebuild_tensor,
           ("torch._utils", "_rebuild_tensor_v2"): _rebuild_tensor_v2,
           ("torch._utils", "_rebuild_tensor_v3"): _rebuild_tensor_v3,
           ("torch._utils", "_rebuild_parameter"): _rebuild_parameter,
           ("torch.storage", "UntypedStorage"): _ElemType("UntypedStorage", "<u1"),
           **{("torch", n): _ElemType(n, dt) for n, dt in STORAGE_DTYPES.items()},
           **{("torch", n): _ElemType(n, dt) for n, dt in TENSOR_DTYPES.items()}}


class _Unpickler(pickle.Unpickler):
    """Resolves only :data:`ALLOWED`; storages (persistent ids) are recorded in ``storages``."""

    def __init__(self, fh, path, storages: Dict[str, _Storage]):
        super().__init__(fh)
        self._path, self._storages = path, storages

    def find_class(self, module, name):
        try:
            return ALLOWED[(module, name)]
        except (KeyError, TypeError):
            raise UnsafeFileError(self._path, f"{module}.{name}") from None

    def persistent_load(self, pid):
        if not (isinstance(pid, tuple) and len(pid) in (5, 6) and pid[0] == "storage"):
            raise pickle.UnpicklingError(f"unknown persistent id {str(pid)[:80]}")
        typ, key, numel = pid[1], str(pid[2]), pid[4]
        if not isinstance(typ, _ElemType) or not isinstance(numel, int) or numel < 0:
            raise pickle.UnpicklingError("malformed storage record")
        if len(pid) == 6 and pid[5] is not None:
            raise pickle.UnpicklingError("storage views (files of torch < 0.4) are not supported")
        return self._storages.setdefault(key, _Storage(key, typ, numel))


def _load(fh: io.BytesIO, path, storages):
    """One pickle from ``fh``: first walked opcode by opcode (``pickletools.genops`` builds
    nothing and checks each declared length against the bytes present, so a forged length cannot
    make the unpickler allocate it), then unpickled with the allow-list."""
    start = fh.tell()
    try:
        for _ in pickletools.genops(fh):
            pass
        fh.seek(start)
        return _Unpickler(fh, path, storages).load()
    except (UnsafeFileError, FormatError):
        raise
    except Exception as exc:  # bad bytes or a malformed record: a format problem, never a crash
        raise FormatError(path, f"not a readable torch file ({type(exc).__name__}: {str(exc)[:160]})") from None


def _archive(path, zf: zipfile.ZipFile):
    pkl = [n for n in zf.namelist() if n == "data.pkl" or n.endswith("/data.pkl")]
    if len(pkl) != 1:
        raise FormatError(path, f"a zip without exactly one data.pkl ({len(pkl)} found): not a torch.save file")
    return pkl[0][: -len("data.pkl")]


def _read_zip(path, zf: zipfile.ZipFile, with_data: bool):
    prefix, storages = _archive(path, zf), {}
    info = zf.getinfo(prefix + "data.pkl")
    if info.file_size > _MAX_PICKLE:
        raise FormatError(path, f"data.pkl is {info.file_size} bytes, over the {_MAX_PICKLE}-byte limit")
    obj = _load(io.BytesIO(zf.read(info)), path, storages)
    if not with_data:
        return obj, {}
    names = set(zf.namelist())
    order = zf.read(prefix + "byteorder").decode().strip() if prefix + "byteorder" in names else "little"
    arrays = {}
    for key, st in storages.items():
        member = f"{prefix}data/{key}"
        if member not in names:
            raise FormatError(path, f"storage '{key}' is missing from the archive")
        with zf.open(member) as fh:  # no more than the storage's own size is decompressed
            raw = fh.read(st.numel * st.elem.raw.itemsize)
        arrays[key] = _flat(path, key, raw, st, order)
    return obj, arrays


def _flat(path, key, raw: bytes, st: _Storage, order: str) -> np.ndarray:
    need = st.numel * st.elem.raw.itemsize
    if len(raw) < need:
        raise FormatError(path, f"storage '{key}' holds {len(raw)} bytes, {need} expected")
    raw_dt = st.elem.raw  # (an untyped storage's bytes are taken as they are: little-endian files)
    dt = raw_dt.newbyteorder(">") if order == "big" else raw_dt
    return np.frombuffer(raw, dt, count=st.numel).astype(raw_dt, copy=False)


def _read_legacy(path, fh, with_data: bool):
    storages = {}
    if _load(fh, path, storages) != LEGACY_MAGIC:
        raise FormatError(path, "neither a zip nor a legacy torch.save file (wrong magic number)")
    if _load(fh, path, storages) != LEGACY_PROTOCOL:
        raise FormatError(path, "a legacy torch file of an unknown protocol version")
    info = _load(fh, path, storages)
    obj = _load(fh, path, storages)
    keys = _load(fh, path, storages)
    if not with_data:
        return obj, {}
    if not (isinstance(keys, list) and all(isinstance(k, str) for k in keys)):
        raise FormatError(path, "malformed legacy storage key list")
    order = "little" if not isinstance(info, dict) or info.get("little_endian", True) else "big"
    size = len(fh.getbuffer())
    arrays = {}
    for key in keys:
        st = storages.get(key)
        if st is None:
            raise FormatError(path, f"storage '{key}' is listed but never used")
        count = int.from_bytes(fh.read(8), order)
        if count != st.numel:
            raise FormatError(path, f"storage '{key}' holds {count} elements, {st.numel} expected")
        need, left = st.numel * st.elem.raw.itemsize, size - fh.tell()
        if need > left:  # checked before reading: a forged count must not allocate
            raise FormatError(path, f"storage '{key}' needs {need} bytes, the file has {left} left")
        arrays[key] = _flat(path, key, fh.read(need), st, order)
    return obj, arrays


def _resolve(obj, arrays, memo):
    """``obj`` with every tensor replaced by its array (shared and cyclic containers kept so)."""
    if id(obj) in memo:
        return memo[id(obj)]
    if isinstance(obj, _Tensor):
        out = obj.array(arrays[obj.storage.key])
    elif isinstance(obj, _Storage):
        out = np.array(arrays[obj.key])
    elif isinstance(obj, dict):
        out = memo[id(obj)] = type(obj)()
        for k, v in obj.items():
            out[_resolve(k, arrays, memo)] = _resolve(v, arrays, memo)
    elif isinstance(obj, list):
        out = memo[id(obj)] = []
        out.extend(_resolve(v, arrays, memo) for v in obj)
    elif isinstance(obj, (tuple, set, frozenset)):
        out = type(obj)(_resolve(v, arrays, memo) for v in obj)
    else:
        return obj
    memo[id(obj)] = out
    return out


#: what the zip module raises for a damaged or unsupported archive (encrypted: RuntimeError)
_ZIP_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError, ValueError, RuntimeError)


def _read(path, with_data: bool):
    p = Path(path)
    try:
        fh = open(p, "rb")
    except OSError as exc:
        raise FormatError(p, f"cannot read the file ({exc.strerror or exc})") from None
    with fh:
        try:
            is_zip = zipfile.is_zipfile(fh)
            if is_zip:
                fh.seek(0)
                with zipfile.ZipFile(fh) as zf:
                    return _read_zip(p, zf, with_data)
        except _ZIP_ERRORS as exc:
            raise FormatError(p, f"a damaged zip ({type(exc).__name__}: {str(exc)[:160]})") from None
    return _read_legacy(p, io.BytesIO(read_bytes(p)), with_data)


def read_torch_file(path):
    """The object ``torch.save`` wrote to ``path``, tensors as NumPy arrays; no torch, no code run.

    Raises :class:`~confbench.errors.UnsafeFileError` (naming the global) for a pickle that asks
    for anything outside :data:`ALLOWED`, :class:`~confbench.errors.FormatError` for anything
    else that is not a well-formed torch file.
    """
    obj, arrays = _read(path, with_data=True)
    try:
        return _resolve(obj, arrays, {})
    except NeedsTorch as exc:
        raise FormatError(path, str(exc)) from None
    except (ValueError, TypeError, RecursionError) as exc:
        raise FormatError(path, f"malformed tensor data ({str(exc)[:160]})") from None


def check_torch_file(path) -> None:
    """Read ``path``'s pickles (not its storages) with the same allow-list: raises
    :class:`~confbench.errors.UnsafeFileError` for a file that would run code, returns ``None``
    for one whose pickles ask only for :data:`ALLOWED` names."""
    _read(path, with_data=False)

