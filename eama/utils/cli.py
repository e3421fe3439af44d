"""The one command-line convention of every eama command: `key=value` options, as Hydra users type
them (`python -m eama.train` is Hydra itself; the other commands parse the same shape here), and
`--help` listing each option with its default.

A list option takes `key=a,b` or `key=[a,b]`; a boolean `key=true|false`.
"""
from __future__ import annotations

import inspect
import math
from typing import Any, Callable

STRINGS = "strings"  # the type of a list-of-strings option (paths, names); `list` means integers


def _convert(kind, value: str):
    if kind == STRINGS:
        return [v.strip() for v in value.strip().removeprefix("[").removesuffix("]").split(",") if v.strip()]
    if kind is bool:
        if value.lower() not in ("1", "0", "true", "false", "yes", "no"):
            raise ValueError(value)
        return value.lower() in ("1", "true", "yes")
    if kind in (list, tuple):
        return [int(v) for v in value.strip("[]").split(",") if v]
    return kind(value)


def signature_defaults(fn: Callable, names: dict[str, str] | None = None, skip: tuple[str, ...] = ()) -> dict:
    """{option: default} of `fn`'s keyword parameters, renamed by `names` ({parameter: option}): a
    command's defaults read from the library function it calls, so each default lives in one place.
    A default of None is shown and given as the empty string (the command maps "" back to None)."""
    names = names or {}
    return {names.get(n, n): ("" if p.default is None else p.default)
            for n, p in inspect.signature(fn).parameters.items()
            if p.default is not inspect.Parameter.empty and n not in skip}


def _shown(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (list, tuple)):
        return ",".join(str(v) for v in value)
    return "" if value is None else str(value)


def usage(prog: str, defaults: dict, helps: dict[str, str] | None = None, doc: str = "") -> str:
    """The `--help` text: the command's description, then every option as key=default and what it does."""
    helps = helps or {}
    width = max((len(f"{k}={_shown(v)}") for k, v in defaults.items()), default=0)
    width = min(width, 36)
    lines = [f"usage: python -m {prog} [key=value ...]", ""]
    if doc:
        lines += [doc.strip(), ""]
    lines.append("options (key=default):")
    for k in defaults:
        opt = f"{k}={_shown(defaults[k])}"
        pad = " " * max(1, width - len(opt) + 2)
        lines.append(f"  {opt}{pad}{helps.get(k, '')}".rstrip())
    return "\n".join(lines)


PLUGINS_HELP = ("modules to import first: the outside archs or learners the runs read were made with "
                "(a stored file never imports code)")


def parse_overrides(overrides: list[str], defaults: dict, types: dict | None = None, prog: str = "eama",
                    helps: dict[str, str] | None = None, doc: str = "", plugins: bool = False) -> dict:
    """Parse `key=value` pairs against typed defaults; `--help` / `-h` prints `usage` and exits 0.

    A key's type is `types[key]` if given, else the type of its default (so a default of None
    needs an entry in `types`; `STRINGS` for a list of strings). Unknown keys, items without `=`,
    and values that do not convert fail with a message naming the valid keys or the expected type.
    `plugins=True` (a command that reads runs or checkpoints) adds the option `plugins=[module, ...]`,
    as eama.train has it, and imports those modules here (eama.utils.plugins); it is not returned.
    """
    if plugins:
        defaults, types = {**defaults, "plugins": []}, {**(types or {}), "plugins": STRINGS}
        helps = {**(helps or {}), "plugins": PLUGINS_HELP}
    if "--help" in overrides or "-h" in overrides:
        print(usage(prog, defaults, helps, doc))
        raise SystemExit(0)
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
            name = "list of integers" if kind in (list, tuple) else getattr(kind, "__name__", str(kind))
            raise SystemExit(f"{prog}: {key}={value!r} is not a valid {name}") from None
    if plugins:
        from eama.utils.plugins import PluginError, load_plugins

        try:
            load_plugins(out.pop("plugins"))
        except PluginError as err:
            raise SystemExit(f"{prog}: {err}") from None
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


def device_syntax_problem(device: str) -> str | None:
    """What is wrong with how `device` is spelled (cpu, cuda or cuda:N), or None; no machine is asked."""
    import re

    if not re.fullmatch(r"cpu|cuda(:\d+)?", str(device)):
        return f"device={device!r} unknown; expected cpu, cuda or cuda:N"
    return None


def device_problem(device: str) -> str | None:
    """What is wrong with `device` on this machine (cpu, or a CUDA device this torch sees), or None."""
    import torch

    if device == "cpu":
        return None
    if (problem := device_syntax_problem(device)) is not None:
        return problem
    index = int(device.split(":")[1]) if ":" in device else 0
    if not torch.cuda.is_available() or index >= torch.cuda.device_count():
        return (f"device={device!r}: torch {torch.__version__} sees {torch.cuda.device_count()} CUDA device(s); "
                "use device=cpu or a device it sees")
    return None


def require_device(prog: str, device: str) -> None:
    """One-line SystemExit on a device_problem (a benchmark would otherwise end in torch's traceback,
    e.g. "Torch not compiled with CUDA enabled")."""
    problem = device_problem(device)
    if problem:
        raise SystemExit(f"{prog}: {problem}")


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
