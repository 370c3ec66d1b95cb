"""Files in torch.save's containers written without torch (stdlib pickle opcodes + zipfile), for
the tests of confbench.io.torchfile that must run where torch is not installed (CI).

* :func:`write_torch_zip`: a dict of lists of float32 arrays in the zip container, pickled the way
  ``torch.save`` pickles tensors (``torch._utils._rebuild_tensor_v2`` over ``torch.FloatStorage``
  persistent ids); ``tests/test_checkpoint_safety.py`` checks torch reads it to the same values;
* :func:`write_malicious`: a file whose pickle, when loaded by an unrestricted unpickler,
  creates ``target`` (``io.open(target, "w")``): as a zip container, or as a plain pickle.
"""
import pickle
import struct
import zipfile


def _str(s: str) -> bytes:
    b = s.encode()
    return b"X" + struct.pack("<I", len(b)) + b


def _int(i: int) -> bytes:
    return b"J" + struct.pack("<i", i)


def _tuple(items) -> bytes:
    return b"(" + b"".join(items) + b"t"


def _tensor(key: str, a, stride=None) -> bytes:
    storage = _tuple([_str("storage"), b"ctorch\nFloatStorage\n", _str(key), _str("cpu"), _int(a.size)]) + b"Q"
    stride = stride or [s // a.itemsize for s in a.strides]
    args = _tuple([storage, _int(0), _tuple([_int(n) for n in a.shape]), _tuple([_int(s) for s in stride]),
                   b"\x89", b"ccollections\nOrderedDict\n)R"])
    return b"ctorch._utils\n_rebuild_tensor_v2\n" + args + b"R"


def _zip(path, pkl: bytes, storages=()) -> None:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("archive/data.pkl", pkl)
        z.writestr("archive/byteorder", "little")
        z.writestr("archive/version", "3\n")
        for key, raw in storages:
            z.writestr(f"archive/data/{key}", raw)


def write_torch_zip(path, lists: dict, stride=None) -> None:
    """``{name: [float32 C-contiguous array, ...]}`` as torch.save would write it (zip container);
    ``stride`` (elements) overrides every tensor's strides, to build a malformed file."""
    body, storages = [], []
    for name, arrays in lists.items():
        items = []
        for a in arrays:
            key = str(len(storages))
            items.append(_tensor(key, a, stride))
            storages.append((key, a.astype("<f4").tobytes()))
        body.append(_str(name) + b"]" + (b"(" + b"".join(items) + b"e" if items else b""))
    _zip(path, b"\x80\x02}(" + b"".join(body) + b"u.", storages)


class _CreatesFile:
    def __init__(self, target):
        self.target = str(target)

    def __reduce__(self):
        return (open, (self.target, "w"))


def write_malicious(path, target, container: str = "zip") -> None:
    """A ``.pth`` whose pickle would create ``target``: ``container`` "zip" (torch's zip layout,
    ``{"uncert_est": [<io.open(target)>]}``) or "pickle" (that dict as one plain pickle)."""
    pkl = pickle.dumps({"uncert_est": [_CreatesFile(target)]}, protocol=2)
    if container == "zip":
        _zip(path, pkl)
    else:
        with open(path, "wb") as fh:
            fh.write(pkl)
