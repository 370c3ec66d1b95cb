"""PSMNet's own confidence: summaries of its softmax over 192 disparities (``psmnet`` input).

The ``psmnet`` input (:mod:`confbench.inputs.psmnet`) provides, per pixel, statistics of the
distribution p(d), d = 0..191 px, from which PSMNet regresses its disparity (the expectation).
These methods read them; they cost nothing themselves (the work is done by the input network,
so their time in Table III is only a copy) and are unavailable with any other input.

Family ``"other"``: they are neither trained confidence networks of their own (``learned-onnx``)
nor hand-crafted functions of a disparity map; they read the input network's distribution.

=================  =====================  ================================================  =========
method             aux map                statistic                                         higher =
=================  =====================  ================================================  =========
``psmnet-peak``    ``psmnet_peak``        max_d p(d)                                        better
``psmnet-entropy`` ``psmnet_entropy``     -sum_d p(d) ln p(d), nats                         worse
``psmnet-ratio``   ``psmnet_ratio``       p(2nd mode) / p(1st mode), modes = local maxima   worse
``psmnet-std``     ``psmnet_std``         sqrt(sum_d p(d) (d - E[d])^2), px                 worse
``psmnet-mad``     ``psmnet_mad``         sum_d p(d) |d - E[d]|, px                         worse
=================  =====================  ================================================  =========

The maps are returned as they are; for "higher = worse" statistics the method is registered
with ``higher_is_better=False`` and the runner negates before ranking.
"""
from __future__ import annotations

import numpy as np

from .base import register_method

_PROV = ("statistic of PSMNet's softmax over 192 disparities (Chang & Chen, CVPR 2018; "
         "KITTI 2015 checkpoint); see confbench/inputs/psmnet.py")

_STATS = {
    "peak": (True, "PSMNet peak probability max_d p(d) (higher = more confident)."),
    "entropy": (False, "PSMNet softmax entropy -sum p ln p, nats (lower = more confident)."),
    "ratio": (False, "PSMNet second/first mode probability ratio, 0 = unimodal (lower = more confident)."),
    "std": (False, "PSMNet softmax standard deviation around its disparity, px (lower = more confident)."),
    "mad": (False, "PSMNet softmax expected absolute deviation from its disparity, px (lower = more confident)."),
}


def _reader(stat: str):
    aux = f"psmnet_{stat}"

    def read(inputs):
        return np.asarray(inputs.aux[aux], np.float32)
    read.__name__ = f"psmnet_{stat}"
    read.__doc__ = _STATS[stat][1]
    return read


for _stat, (_hib, _doc) in _STATS.items():
    register_method(f"psmnet-{_stat}", family="other", needs={"disparity", f"aux:psmnet_{_stat}"},
                    higher_is_better=_hib, description=_doc, provenance=_PROV)(_reader(_stat))
