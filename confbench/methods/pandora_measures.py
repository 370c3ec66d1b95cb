"""Pandora's (CNES) cost-volume confidence measures as confbench methods (optional baseline).

``pip install confbench[pandora]`` (Pandora >= 1.9 from PyPI). The methods are
registered only when ``pandora`` imports, so a confbench without the extra has
no Pandora methods (``confbench methods`` does not list them) instead of
methods that fail on every frame.

The same cost volume the other cost-volume measures read is handed to
Pandora's own Python API (``pandora.cost_volume_confidence``'s
``Ambiguity`` / ``Risk`` ``confidence_prediction``):

* ``pandora-ambiguity``: 1 - ambiguity (Sarrazin et al., "Ambiguity concept in
  stereo matching pipeline", ISPRS 2021): the number of disparities whose
  normalised cost is within eta of the minimum, integrated over eta in
  [0, 0.7) step 0.01. Higher = more confident (Pandora's own sign).
* ``pandora-risk-max`` / ``pandora-risk-min``: minus Pandora's risk_max /
  risk_min (the spread, in disparity steps, of the disparities within eta of the
  minimum, averaged over eta); negated so higher = more confident.

**Per-image normalisation (matters for pooled AUC).** Pandora normalises the
costs by the global min / max of *each* cost volume before thresholding with
eta, and (``normalization=True``, Pandora's default) rescales the ambiguity of
each image to [0, 1] between its 1st and 99th percentiles. Values are therefore
comparable within an image but not across images: a pooled (all frames
together) AUC mixes differently scaled frames; the per-image protocol does not.
Recorded in every method's provenance.

Conversion: confbench's ``cv[d, y, x]`` (left x vs right x - d, +inf undefined)
becomes Pandora's ``(row, col, disp)`` volume with disparity -d (Pandora's right
pixel is x + disp), ``disp`` ascending from -(D-1) to 0, undefined costs NaN; the
per-pixel disparity grid (Pandora's ``img_left["disparity"]`` min/max) spans the
pixel's finite costs, so undefined disparities are outside the grid (Pandora
then ignores them rather than counting them as ambiguous). ``type_measure`` is
"min" (lower = better).

**Guard rows (Pandora 1.9 reads freed memory).** Pandora 1.9.0's C++ kernels
(``cost_volume_confidence_cpp``) take the per-pixel minimum cost from
``min_max_cost`` (``cpp/src/cost_volume_confidence_tools.cpp``), which returns
``unchecked`` views of two arrays local to it: the arrays are freed when it
returns, and the kernels then read the freed block while their own allocations
(``new float[n_disp]``, the malloc's free-list pointers) overwrite its start.
The first pixels then get a garbage minimum: the ambiguity varies between runs,
and in ``compute_risk_and_sampled_risk`` a minimum below every cost leaves no
disparity within eta, ``static_cast<int>(inf)`` indexes ``disparity_range`` at
INT_MIN and the process dies (SIGSEGV). Our inputs are not the cause (the
reproduction in tests/test_pandora_upstream.py uses Pandora's own arrays).
:func:`to_pandora` therefore puts :func:`guard_rows` all-NaN rows (disparity grid
= the full range, so Pandora counts them as ambiguous and never finds them
empty) before the image, covering at least :data:`GUARD_BYTES` of the freed
block; they change neither the global min / max nor, since the percentile
normalisation is applied here on the image's rows only, any output pixel, and
are cut off the result. See docs/cost_measures.md.
"""
from __future__ import annotations

import importlib.util

import numpy as np

from ..errors import InputError
from .base import register_method
from .checks import call_in_context

FAMILY = "cost-volume"
PANDORA_MEASURES = ("pandora-ambiguity", "pandora-risk-max", "pandora-risk-min")
_NOTE = ("Pandora (CNES) via its Python API; costs normalised by each volume's min/max and ambiguity "
         "rescaled per image (1st-99th percentile) when normalization=True: comparable within an image, "
         "not across images (pooled AUC mixes scales)")

#: found without importing it: pandora + xarray take ~2 s to import, paid only when a Pandora
#: measure runs (the registry imports this module in every process)
HAVE_PANDORA = all(importlib.util.find_spec(m) is not None for m in ("pandora", "xarray"))


def _pandora():
    """(xarray, Ambiguity, Risk), imported at first use; InputError when they cannot be."""
    if not HAVE_PANDORA:
        raise InputError("pandora is not installed; fix: pip install 'confbench[pandora]'")
    try:
        import xarray as xr
        from pandora.cost_volume_confidence.ambiguity import Ambiguity
        from pandora.cost_volume_confidence.risk import Risk
    except ImportError as exc:
        raise InputError(f"pandora is installed but does not import ({exc}); fix: "
                         "pip install --force-reinstall 'confbench[pandora]'") from None
    return xr, Ambiguity, Risk


#: bytes at the start of Pandora's freed minimum image the guard rows cover beyond 4 * n_disp: its
#: kernels overwrite 16 bytes of free-list pointers, 4 * n_disp + 16 of ``new float[n_disp]`` and a
#: few blocks of < 100 bytes (``buffer_info``); 32 bytes were seen overwritten. Cost: KITTI (1242
#: columns, 192 disparities) gets 4 guard rows beside its 375 (~1 % more pixels)
GUARD_BYTES = 1 << 14


def guard_rows(n_disp: int, width: int) -> int:
    """All-NaN rows :func:`to_pandora` puts first: >= 4 * n_disp + GUARD_BYTES bytes of float32 pixels."""
    return -(-(4 * n_disp + GUARD_BYTES) // (4 * width))


def to_pandora(cv, guard: bool = True):
    """(disp, cv, img_left, img_right) xarray datasets for Pandora from a confbench (D, H, W) volume.

    With ``guard`` (the default), :func:`guard_rows` all-NaN rows come first (module docstring):
    image row y is Pandora's row ``y + guard_rows(D, W)``; ``guard=False`` is the plain conversion
    (the upstream reproduction)."""
    xr = _pandora()[0]
    a = np.asarray(cv, dtype=np.float32)
    if a.ndim != 3 or a.shape[0] < 2:
        raise InputError(f"cost volume: expected (D, H, W) with D >= 2, got shape {a.shape}")
    D, H, W = a.shape
    G = guard_rows(D, W) if guard else 0
    data = np.full((G + H, W, D), np.nan, dtype=np.float32)
    data[G:] = np.moveaxis(a[::-1], 0, -1)  # index k <-> pandora disp k - (D-1) <-> d = D-1-k
    fin = np.isfinite(data)
    data[~fin] = np.nan
    disps = np.arange(-(D - 1), 1, dtype=np.int64)
    any_fin = fin.any(axis=2)
    kmin = np.where(any_fin, fin.argmax(axis=2), 0)
    kmax = np.where(any_fin, D - 1 - fin[:, :, ::-1].argmax(axis=2), D - 1)
    grid = np.stack([disps[kmin], disps[kmax]]).astype(np.float32)
    rows, cols = np.arange(G + H), np.arange(W)
    cvd = xr.Dataset({"cost_volume": (("row", "col", "disp"), data)},
                     coords={"row": rows, "col": cols, "disp": disps})
    cvd.attrs = {"type_measure": "min", "subpixel": 1, "measure": "confbench", "offset_row_col": 0,
                 "window_size": 1, "crs": None, "transform": None, "band_correl": None,
                 "disparity_source": None, "no_data_img": -9999, "cmax": float(np.nanmax(data)) if fin.any() else 0.0}
    img_left = xr.Dataset({"disparity": (("band_disp", "row", "col"), grid)},
                          coords={"band_disp": ["min", "max"], "row": rows, "col": cols})
    img_right = xr.Dataset(coords={"row": rows, "col": cols})
    disp = xr.Dataset(coords={"row": rows, "col": cols})
    return disp, cvd, img_left, img_right


def _indicator(ds, suffix, skip_rows: int = 0):
    """The ``confidence_measure`` indicator ending in ``suffix``, rows from ``skip_rows`` on."""
    names = [str(n) for n in ds.coords["indicator"].values]
    hit = [n for n in names if n.endswith(suffix)]
    if len(hit) != 1:
        raise InputError(f"pandora output has indicators {names}; expected one ending in {suffix!r}")
    return ds["confidence_measure"].sel(indicator=hit[0]).values[skip_rows:].astype(np.float32)


def pandora_ambiguity(cv, eta_max: float = 0.7, eta_step: float = 0.01, normalization: bool = True):
    """1 - Pandora's ambiguity (higher = more confident), via ``Ambiguity.confidence_prediction``."""
    disp, cvd, il, ir = to_pandora(cv)
    skip = cvd.sizes["row"] - np.shape(cv)[1]
    Ambiguity = _pandora()[1]
    amb = Ambiguity(confidence_method="ambiguity", eta_max=float(eta_max), eta_step=float(eta_step),
                    normalization=False)
    _, out = amb.confidence_prediction(disp, il, ir, cvd)
    conf = _indicator(out, "ambiguity", skip)
    if not normalization:
        return conf
    # Pandora's own percentile normalisation, over the image's rows only (not the guard rows)
    return (1 - amb.normalize_with_percentile(1 - conf)).astype(np.float32)


def pandora_risk(cv, which: str = "max", eta_max: float = 0.7, eta_step: float = 0.01):
    """Minus Pandora's risk_max / risk_min (higher = more confident), via ``Risk.confidence_prediction``."""
    disp, cvd, il, ir = to_pandora(cv)
    Risk = _pandora()[2]
    risk = Risk(confidence_method="risk", eta_max=float(eta_max), eta_step=float(eta_step))
    _, out = risk.confidence_prediction(disp, il, ir, cvd)
    return -_indicator(out, f"risk_{which}", cvd.sizes["row"] - np.shape(cv)[1])


if HAVE_PANDORA:

    @register_method("pandora-ambiguity", family=FAMILY, needs={"cost_volume"}, provenance=_NOTE, auto=False,
                     crash_isolated=True)
    def _m_amb(inputs, eta_max: float = 0.7, eta_step: float = 0.01, normalization: bool = True):
        """Pandora ambiguity (CNES): 1 - integrated count of near-minimum disparities, per-image normalised."""
        return call_in_context(inputs, pandora_ambiguity, inputs.cost_volume, eta_max, eta_step, normalization)

    @register_method("pandora-risk-max", family=FAMILY, needs={"cost_volume"}, provenance=_NOTE, auto=False,
                     crash_isolated=True)
    def _m_rmax(inputs, eta_max: float = 0.7, eta_step: float = 0.01):
        """Pandora risk_max (CNES), negated: spread of near-minimum disparities (higher = more confident)."""
        return call_in_context(inputs, pandora_risk, inputs.cost_volume, "max", eta_max, eta_step)

    @register_method("pandora-risk-min", family=FAMILY, needs={"cost_volume"}, provenance=_NOTE, auto=False,
                     crash_isolated=True)
    def _m_rmin(inputs, eta_max: float = 0.7, eta_step: float = 0.01):
        """Pandora risk_min (CNES), negated (higher = more confident)."""
        return call_in_context(inputs, pandora_risk, inputs.cost_volume, "min", eta_max, eta_step)
