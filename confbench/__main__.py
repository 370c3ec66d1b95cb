"""``python -m confbench ...`` is the same as ``confbench ...``."""
from .cli import main

raise SystemExit(main())
