"""An example third-party confidence method: ten lines, registered by entry point.

Install with ``pip install -e examples/plugin_example``; ``confbench methods``
then lists ``example-smooth``.
"""
import numpy as np
from scipy.ndimage import uniform_filter

from confbench.methods import register_method


@register_method("example-smooth", family="hand-crafted", needs={"disparity"})
def example_smooth(inputs, radius: int = 2):
    """Negative local absolute deviation from the window mean (a toy measure)."""
    d = np.nan_to_num(inputs.disparity, nan=0.0)
    mean = uniform_filter(d, size=2 * radius + 1, mode="nearest")
    return -np.abs(d - mean).astype(np.float32)
