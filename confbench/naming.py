"""File-name-safe names: the one slug function for results folders, caches and figures."""
from __future__ import annotations

import re

_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]+")


def slug(text) -> str:
    """``text`` as one safe path component: runs of characters other than letters, digits and
    ``. _ + -`` become ``_`` (frame ids such as ``Q/Motorcycle`` -> ``Q_Motorcycle``); never empty,
    ``.`` or ``..``."""
    s = _UNSAFE.sub("_", str(text)).strip("_")
    return s if s not in ("", ".", "..") else "_"
