"""`key=value` command-line parsing shared by the small CLIs (bench, render, evaluate, attribute).

(The training entry point uses Hydra; these tools take a handful of typed options.)
"""
from __future__ import annotations

import math
from typing import Any


def _convert(kind: type, value: str):
    if kind is bool:
        if value.lower() not in ("1", "0", "true", "false", "yes", "no"):
            raise ValueError(value)
        return value.lower() in ("1", "true", "yes")
    if kind in (list, tuple):
        return [int(v) for v in value.strip("[]").split(",") if v]
    return kind(value)


def parse_overrides(overrides: list[str], defaults: dict, types: dict | None = None, prog: str = "eama") -> dict:
    """Parse `key=value` pairs against typed defaults.

    A key's type is `types[key]` if given, else the type of its default (so a default of None
    needs an entry in `types`). Unknown keys, items without `=`, and values that do not convert
    fail with a message naming the valid keys or the expected type.
    """
    types = dict(types or {})
    out = dict(defaults)
    for item in overrides:
        if "=" not in item:
            raise SystemExit(f"{prog}: argument {item!r} is not key=value; known keys: {', '.join(sorted(defaults))}")
        key, value = item.split("=", 1)
        if key not in defaults:
            raise SystemExit(f"{prog}: unknown key {key!r}; expected one of {', '.join(sorted(defaults))}")
        kind = types.get(key, type(defaults[key]))
        try:
            out[key] = _convert(kind, value)
        except ValueError:
            raise SystemExit(f"{prog}: {key}={value!r} is not a valid {kind.__name__}") from None
    return out


def require(prog: str, args: dict, minimum: dict[str, int] | None = None, choices: dict[str, Any] | None = None) -> None:
    """One-line SystemExit for a parsed option below its minimum or outside its choices (a list
    option: every item must be one of them)."""
    for key, lo in (minimum or {}).items():
        if args[key] < lo:
            raise SystemExit(f"{prog}: {key}={args[key]} must be >= {lo}")
    for key, allowed in (choices or {}).items():
        value = args[key]
        items = value if isinstance(value, list) else [value]
        if not items or any(v not in allowed for v in items):
            raise SystemExit(f"{prog}: {key}={value!r} unknown; expected {'some' if isinstance(value, list) else 'one'} "
                             f"of {list(allowed)}")


def one_line(err: BaseException) -> str:
    """An exception's message on one line (multi-line library messages joined with '; ')."""
    lines = [ln.strip(" -\t") for ln in str(err).splitlines() if ln.strip()]
    return "; ".join(lines) if lines else type(err).__name__


def json_safe(obj: Any) -> Any:
    """NaN/inf floats -> None, recursively: strict JSON has neither (e.g. a rate over 0 episodes)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj
