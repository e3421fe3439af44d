"""`python -m eama.bench NAME key=value ...`: dispatch to eama.bench.NAME.main(overrides).

Each benchmark prints human-readable progress and, as its LAST line, one JSON object.
"""
from __future__ import annotations

import importlib
import pkgutil
import sys

import eama.bench as _pkg


def _available() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(_pkg.__path__) if not m.name.startswith("_"))


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    names = _available()
    if argv and argv[0] in ("--help", "-h"):
        print("usage: python -m eama.bench NAME [key=value ...]   (python -m eama.bench NAME --help: its options)\n\n"
              + (__doc__ or "").strip() + "\n\nbenchmarks: " + ", ".join(names))
        raise SystemExit(0)
    if not argv or argv[0] not in names:
        given = argv[0] if argv else "(nothing)"
        sys.exit(f"eama.bench: unknown benchmark {given!r}; expected one of {names}, e.g. "
                 "`python -m eama.bench env scenario=3a2b num_envs=1024`")
    from hydra.errors import HydraException

    from eama.utils.cli import one_line

    try:
        importlib.import_module(f"eama.bench.{argv[0]}").main(argv[1:])
    except (ValueError, KeyError, HydraException) as err:  # a setting the option checks could not see
        sys.exit(f"eama.bench {argv[0]}: {one_line(err)}")


if __name__ == "__main__":
    main()
