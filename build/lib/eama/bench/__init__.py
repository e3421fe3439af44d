"""Benchmarks (`python -m eama.bench NAME ...`). Speed is measured here, never in tests."""
from __future__ import annotations

from eama.cli import parse_overrides, require  # noqa: F401  (the benchmarks' key=value parsing and checks)
