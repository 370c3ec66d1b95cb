"""confbench: benchmark stereo disparity-confidence estimation."""
__version__ = "0.1.0"
