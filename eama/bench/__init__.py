"""Benchmarks (`python -m eama.bench NAME ...`). Speed is measured here, never in tests."""
from __future__ import annotations


def parse_overrides(overrides: list[str], defaults: dict) -> dict:
    """Parse `key=value` pairs against typed defaults; unknown keys fail with the valid ones."""
    out = dict(defaults)
    for item in overrides:
        if "=" not in item:
            raise SystemExit(f"expected key=value, got {item!r}; keys: {sorted(defaults)}")
        key, value = item.split("=", 1)
        if key not in defaults:
            raise SystemExit(f"unknown key {key!r}; expected one of {sorted(defaults)}")
        kind = type(defaults[key])
        if kind is bool:
            out[key] = value.lower() in ("1", "true", "yes")
        elif kind in (list, tuple):
            out[key] = [int(v) for v in value.strip("[]").split(",") if v]
        else:
            out[key] = kind(value)
    return out
