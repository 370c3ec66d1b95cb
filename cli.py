"""Thin entry point: ``python cli.py ...`` is the same as ``confbench ...``."""
from confbench.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
