"""The fused pass over a cost volume: the statistics of every requested cost-curve measure at once.

The cost-curve measures (:mod:`confbench.methods.cost_measures`) are formulas on a few per-pixel
statistics of the curve c(d) (c1, d1, c2, d2, second local minimum, sums, neighbours of d1,
softmax-style sums). :func:`statistics` computes any subset of them in one traversal of the
volume (kernel: :mod:`confbench.methods.cost_fused_kernels`; bitwise equal to the per-measure
reference kernels except the exponential sums, which agree to the bound stated there and
tested in ``tests/test_cost_fused.py``).

A **request** names what is needed: ``local`` (second local minimum, number of minima), ``nb``
(the neighbours of d1), ``exps`` (a tuple of (mode, scale) exponential sums, modes as in
``cost_measures_kernels.exp_sums``) and ``rmin`` (the right volume's per-pixel minimum, LRD).
:func:`request_of` gives a method's request from its name and parameters.

**Batching** (one pass for all the cost measures of a frame): the runner calls
:func:`run_batch` once per task with every cost-curve method it will run (the methods' shared
``batch`` hook, :func:`confbench.run.execute._run_batches`); the statistics of the union of
their requests are stored on the task's :class:`~confbench.frame.Inputs` (``extra``) and each
method then finds its statistics there (:func:`cached`), so the volume is traversed once.
Timing convention: the fused pass is timed once and its time split **equally** among the
methods of the batch; each method's ``time_ms`` = its own finishing step + that share (the share
is also reported on its row as ``shared_ms``). A method run alone pays the whole pass for its own
request. The values do not depend on batching (each statistic is computed independently of the
others requested).
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Dict, Iterable, Optional

import numpy as np

from . import cost_fused_kernels as _k

#: the ``extra`` slot of Inputs holding the batch's statistics
SLOT = "cost_fused"
#: recorded in every cost-curve method's record (run.json) and result key
KERNEL = "fused cost-curve pass v1 (cost_fused_kernels; exp terms by exp_neg, <= 4 ulp of np.exp)"
TIMING = ("time_ms = own step + an equal share (shared_ms) of the fused pass run once for all the "
          "cost-curve methods of the frame; a method run alone pays the whole pass")

_LOCAL = {"pkr", "apkr", "mm", "wmn", "noi"}
_NB = {"cur", "lc"}
_BASE = {"msm", "pkrn", "apkrn", "mmn", "wmnn", "dam", "uc", "acc", "dsm", "samm", "lrd"}
_EXP = {"mlm": (0, "sigma"), "aml": (1, "sigma"), "per": (2, "s"), "nem": (3, "temperature")}


def exp_scale(mode: int, value: float) -> float:
    """The kernel scale of exponential mode ``mode`` from the measure's parameter."""
    v = float(value)
    return 1.0 / (2.0 * v * v) if mode in (0, 1) else (1.0 / (v * v) if mode == 2 else 1.0 / v)


def request_of(name: str, params: dict) -> Optional[dict]:
    """The statistics method ``name`` needs from the volume (None: not a fused measure)."""
    if name in _EXP:
        mode, key = _EXP[name]
        v = params.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not v > 0:
            return None  # the measure itself reports the bad parameter
        return dict(local=False, nb=False, exps=((mode, exp_scale(mode, params[key])),), rmin=False)
    if name in _LOCAL | _NB | _BASE:
        return dict(local=name in _LOCAL, nb=name in _NB, exps=(), rmin=name == "lrd")
    return None


def union(requests: Iterable[dict]) -> dict:
    out = dict(local=False, nb=False, exps=(), rmin=False)
    for r in requests:
        out["local"] |= r["local"]
        out["nb"] |= r["nb"]
        out["rmin"] |= r["rmin"]
        out["exps"] += tuple(e for e in r["exps"] if e not in out["exps"])
    return out


def covers(st: Optional[dict], req: dict) -> bool:
    """Whether the statistics ``st`` hold everything ``req`` asks for."""
    if st is None:
        return False
    return ((not req["local"] or "c2m" in st) and (not req["nb"] or "lo" in st)
            and (not req["rmin"] or "rmin" in st) and all(exp_key(*e) in st for e in req["exps"]))


def exp_key(mode: int, scale: float) -> str:
    return f"exp{int(mode)}:{float(scale)!r}"


def threads() -> int:
    """Row bands for the pass: numba's thread count (capped by confbench.threads.cap_threads)."""
    try:
        import numba

        return max(1, int(numba.get_num_threads()))
    except Exception:
        return 1


def _bands(H: int, parts: int):
    edges = np.linspace(0, H, max(1, min(parts, H)) + 1).astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def _run(fn, H: int, nthreads: int):
    bands = _bands(H, nthreads * 4 if nthreads > 1 else 1)
    if nthreads <= 1 or len(bands) == 1:
        for a, b in bands:
            fn(a, b)
        return
    with ThreadPoolExecutor(max_workers=nthreads) as pool:
        for f in [pool.submit(fn, a, b) for a, b in bands]:
            f.result()


def _partners(modes: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """Pairs of exponential modes with the same terms: MLM (0) and NEM (3) both use
    exp(-(c - c1) s), AML (1) and PER (2) exp(-(c - c1)^2 s); at the same float32 scale the
    kernel computes the terms once for both (with the defaults MLM's 1/(2 0.3^2) and NEM's 1/0.18
    are the same float32)."""
    out = np.full(modes.shape[0], -1, np.int64)
    for k in range(modes.shape[0]):
        if out[k] != -1:
            continue
        for j in range(k + 1, modes.shape[0]):
            if out[j] == -1 and (modes[k] in (0, 3)) == (modes[j] in (0, 3)) and scales[k] == scales[j]:
                out[k], out[j] = j, -2
                break
    return out


def statistics(cv: np.ndarray, req: dict, rcv: Optional[np.ndarray] = None,
               nthreads: Optional[int] = None) -> Dict[str, np.ndarray]:
    """The statistics ``req`` asks for (plus c1, d1, c2, d2, csum, cmax, nfinite always) of the
    float32 (D, H, W) volume ``cv`` in one pass (``rcv``: the right volume, for ``rmin``)."""
    D, H, W = cv.shape
    nthreads = threads() if nthreads is None else max(1, int(nthreads))
    f = lambda: np.empty((H, W), np.float32)  # noqa: E731
    i = lambda: np.empty((H, W), np.int32)  # noqa: E731
    local, nbr = bool(req["local"]), bool(req["nb"])
    st = dict(c1=f(), d1=i(), c2=f(), d2=i(), csum=f(), cmax=f(), nfinite=i(), nlocal=i(),
              c2m=f() if local else np.empty((1, 1), np.float32), d2m=i() if local else np.empty((1, 1), np.int32),
              lo=f() if nbr else np.empty((1, 1), np.float32), hi=f() if nbr else np.empty((1, 1), np.float32))
    exps = tuple(req["exps"])
    modes = np.array([m for m, _ in exps], np.int64)
    scales = np.array([s for _, s in exps], np.float32)
    expo = np.empty((len(exps), H, W), np.float64)
    partner = _partners(modes, scales)
    _run(lambda a, b: _k.fused_rows(cv, a, b, local, nbr, modes, scales, partner, st["c1"], st["d1"], st["c2"], st["d2"],
                                    st["csum"], st["cmax"], st["nfinite"], st["nlocal"], st["c2m"], st["d2m"],
                                    st["lo"], st["hi"], expo), H, nthreads)
    if not local:
        for k in ("c2m", "d2m", "nlocal"):
            del st[k]
    if not nbr:
        del st["lo"], st["hi"]
    for j, e in enumerate(exps):
        st[exp_key(*e)] = expo[j]
    if req.get("rmin") and rcv is not None:
        rm = np.empty(rcv.shape[1:], np.float32)
        _run(lambda a, b: _k.column_min(rcv, a, b, rm), rcv.shape[1], nthreads)
        st["rmin"] = rm
    return st


def cached(inputs, req: dict) -> Optional[dict]:
    """The batch's statistics stored on ``inputs`` when they cover ``req`` and belong to its volume."""
    slot = getattr(inputs, "extra", {}).get(SLOT) if inputs is not None else None
    if not slot or slot["volume"] != (id(inputs.cost_volume), id(inputs.right_cost_volume)):
        return None
    return slot["stats"] if covers(slot["stats"], req) else None


def run_batch(inputs, methods) -> None:
    """Compute, in one pass, the statistics every method in ``methods`` (configured cost-curve
    methods) needs, and store them on ``inputs`` for :func:`cached`."""
    reqs = [r for r in (request_of(m.name, m.params) for m in methods) if r is not None]
    if not reqs or inputs.cost_volume is None:
        return
    req = union(reqs)
    cv = np.ascontiguousarray(inputs.cost_volume, dtype=np.float32)
    rcv = inputs.right_cost_volume
    rcv = np.ascontiguousarray(rcv, dtype=np.float32) if (req["rmin"] and rcv is not None) else None
    st = statistics(cv, req, rcv)
    inputs.extra[SLOT] = {"volume": (id(inputs.cost_volume), id(inputs.right_cost_volume)), "stats": st}


def release(inputs) -> None:
    """Drop the batch's statistics from ``inputs``."""
    getattr(inputs, "extra", {}).pop(SLOT, None)
