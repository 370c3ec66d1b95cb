"""The Python API's one-call evaluation: confidence maps -> AUC through the runner's own path."""
from __future__ import annotations

from typing import Mapping, Optional, Sequence, Union

import numpy as np


def evaluate(disparity, gt, confidence, *, protocol: Union[str, Mapping, object] = "default",
             higher_is_better: bool = True, masks: Optional[Mapping[str, np.ndarray]] = None) -> dict:
    """AUC of a confidence map (or of a list of frames) under a protocol, computed exactly as
    ``confbench run`` computes it (:func:`confbench.metrics.protocol.select_pixels`, then
    :func:`confbench.metrics.pooling.frame_result` per frame or a pooled
    :class:`~confbench.metrics.pooling.CurveAccumulator` over frames).

    ``disparity``, ``gt``, ``confidence``: (H, W) arrays (px; NaN = invalid), or equal-length
    sequences of them for several frames (pooled or averaged as the protocol says).
    ``higher_is_better=False`` for uncertainties (negated first). ``masks``: named (H, W) bool
    masks per frame for protocols with ``mask != "all"`` (a dict, or a sequence of dicts).
    Returns an :class:`Evaluation` (a dict) of the protocol's figures: ``auc``, ``opt_auc``,
    ``ratio``, ``curve``, ``opt_curve``, ... (AUCs scaled by the protocol, curves unscaled), plus
    ``protocol`` (its text), ``protocol_name`` and ``unit`` (what the AUC is measured in).

    >>> import numpy as np, confbench as cb
    >>> gt = np.full((4, 5), 10.0, np.float32); disp = gt + np.arange(20).reshape(4, 5) / 10
    >>> round(cb.evaluate(disp, gt, -np.abs(disp - gt))["ratio"], 6)
    1.0
    """
    from .metrics.pooling import CurveAccumulator, frame_result
    from .metrics.protocol import get_protocol, select_pixels

    p = get_protocol(protocol)
    frames = _as_frames(disparity, gt, confidence, masks)
    if len(frames) == 1:
        d, g, c, m = frames[0]
        sel = select_pixels(g, m, d, c if higher_is_better else -np.asarray(c, np.float32), p)
        res = dict(frame_result(sel.err, sel.conf, p, gt=sel.gt))
    else:
        with CurveAccumulator(p) as acc:
            for d, g, c, m in frames:
                sel = select_pixels(g, m, d, c if higher_is_better else -np.asarray(c, np.float32), p)
                acc.add(sel.err, sel.conf, gt=sel.gt)
            res = dict(acc.result())
    auc, opt = res.get("auc"), res.get("opt_auc")
    if auc is not None and opt:
        res["ratio"] = float(auc) / float(opt)
    res["protocol"] = p.describe()
    res["protocol_name"] = p.name
    res["unit"] = auc_unit(p)
    return Evaluation(res)


def auc_unit(p) -> str:
    """What an AUC of protocol ``p`` is measured in, e.g. ``"density-EPE AUC x100 (px)"`` or
    ``"density-bad-3 AUC (fraction of pixels)"``."""
    what = {"epe": "EPE", "d1": "D1"}.get(p.metric, f"bad-{p.tau:g}")
    base = "px" if p.metric == "epe" else "fraction of pixels"
    scale = "" if p.scale == 1 else f" x{p.scale:g}"
    return f"density-{what} AUC{scale} ({base}{scale})"


class Evaluation(dict):
    """:func:`evaluate`'s figures: a dict (``r["auc"]``) that also says what its numbers are:
    ``r.auc``, ``r.unit`` (e.g. "density-EPE AUC x100 (px x100)"), ``r.protocol_name``, and a
    repr that shows them together."""

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None

    def __repr__(self) -> str:
        auc = self.get("auc")
        shown = f"{auc:.6g}" if isinstance(auc, (int, float)) else repr(auc)
        return (f"Evaluation(auc={shown} [{self.get('unit')}], opt_auc={self.get('opt_auc')!r}, "
                f"protocol={self.get('protocol_name')!r}, n_frames={self.get('n_frames')!r})")


def _as_frames(disparity, gt, confidence, masks):
    if isinstance(disparity, np.ndarray) and disparity.ndim == 2:
        return [(disparity, gt, confidence, masks or {})]
    n = len(disparity)
    if not (len(gt) == n and len(confidence) == n):
        from .errors import InputError

        raise InputError(f"evaluate: {n} disparity maps but {len(gt)} GT maps and {len(confidence)} confidences")
    ms: Sequence = masks if masks is not None else [{}] * n
    return [(np.asarray(d, np.float32), np.asarray(g, np.float32), np.asarray(c, np.float32), m)
            for d, g, c, m in zip(disparity, gt, confidence, ms)]
