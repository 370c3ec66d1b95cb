"""Metrics: input-disparity quality, confidence ROC curves / AUC, the protocol, aggregation.

Pure functions on arrays; nothing here reads files. See
:mod:`confbench.metrics.disparity`, :mod:`~confbench.metrics.roc`,
:mod:`~confbench.metrics.protocol` and :mod:`~confbench.metrics.pooling`.
"""
from .disparity import bad, d1, disparity_errors, epe, fill_holes_kitti
from .pooling import CurveAccumulator, frame_result
from .protocol import PRESETS, Protocol, get_protocol, select_pixels, valid_pixels
from .roc import (auc, auc_ratio, density_grid, optimal_bad_auc_closed_form, optimal_curve,
                  percentile_auc, percentile_curve, roc_curve)

__all__ = [
    "epe", "bad", "d1", "disparity_errors", "fill_holes_kitti",
    "density_grid", "roc_curve", "optimal_curve", "auc", "auc_ratio",
    "optimal_bad_auc_closed_form", "percentile_curve", "percentile_auc",
    "Protocol", "PRESETS", "get_protocol", "valid_pixels", "select_pixels",
    "frame_result", "CurveAccumulator",
]
