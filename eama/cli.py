"""`key=value` command-line parsing shared by the small CLIs (bench, render, evaluate, attribute).

(The training entry point uses Hydra; these tools take a handful of typed options.)
"""
from __future__ import annotations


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
