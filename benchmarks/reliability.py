"""Reliability benchmark: fuzzed files through every reader, kill -9 at random moments during a run,
and bad-input scenarios; writes results/reliability/. Usage: python benchmarks/reliability.py [--help]

The machinery (fault injection, scenarios, the kill test) lives in tests/helpers/reliability.py,
which the test suite (tests/test_reliability.py) exercises on small cases.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "helpers"))
from reliability import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main())
