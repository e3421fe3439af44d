"""Benchmarks (`python -m eama.bench NAME ...`). Speed is measured here, never in tests.

Each benchmark parses its key=value options with eama.utils.cli (parse_overrides, require)."""
