"""Where confbench keeps what it generates once per user: ``$CONFBENCH_CACHE`` or
``~/.cache/confbench`` (the bundled sample, models, DDCV's dispatch choice and compiled kernels)."""
from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path:
    """``$CONFBENCH_CACHE`` (``~`` expanded) or ``~/.cache/confbench``; not created here."""
    env = os.environ.get("CONFBENCH_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "confbench"
