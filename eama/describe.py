"""`python -m eama.describe [profile=authors] [revision=N] [ant.max_torque=15 ...] [out=...] [episodes=16]`:
measure the Ant and the Bug in simulation (Figure 1 of the paper) and the team balance
(eama/envs/describe.py says what each number is).

A key with a dot is an arena setting (`ant.max_torque=15`, `physics.substeps=10`), as in
`make_env(**{"ant.max_torque": 15})`; the value is read as JSON when it parses, else as a word.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from eama.envs import DEFAULT_PROFILE, EnvConfig
from eama.envs.describe import describe
from eama.utils.cli import parse_overrides, signature_defaults, usage

# the library's defaults (eama.envs.describe.describe), plus the arena's profile and revision and a JSON copy
DEFAULTS = {"profile": DEFAULT_PROFILE, "revision": 0, **signature_defaults(describe, skip=("cfg", "overrides")), "json": ""}
HELP = {"profile": "arena profile (authors, paper)", "revision": "the profile's revision (0: its latest)",
        "out": "where to save the Figure-1 chart (PNG)", "episodes": "arena episodes per balance scenario",
        "seed": "seed of the arena episodes", "balance": "run the balance contests",
        "limits": "measure how far joints pass their limits", "json": "also write all numbers to this JSON file",
        "<section>.<field>": "an arena setting, e.g. ant.max_torque=15 (any number of them)"}


def arena_settings(items: list[str]) -> dict:
    """`section.field=value` items as make_env overrides (JSON values where they parse)."""
    out = {}
    for item in items:
        key, _, value = item.partition("=")
        try:
            out[key.replace(".", "__")] = json.loads(value)
        except json.JSONDecodeError:
            out[key.replace(".", "__")] = value  # a word: a string setting
    return out


def main(argv: list[str] | None = None) -> dict:
    argv = list(sys.argv[1:] if argv is None else argv)
    doc = __doc__.split("\n\n")[0]
    if "--help" in argv or "-h" in argv:
        print(usage("eama.describe", dict(DEFAULTS, **{"<section>.<field>": ""}), HELP, doc))
        raise SystemExit(0)
    dotted = [a for a in argv if "=" in a and "." in a.partition("=")[0]]
    args = parse_overrides([a for a in argv if a not in dotted], DEFAULTS, prog="eama.describe", helps=HELP, doc=doc)
    if args["episodes"] < 1:
        raise SystemExit(f"eama.describe: episodes={args['episodes']} must be >= 1")
    overrides = arena_settings(dotted)
    try:
        cfg = EnvConfig.from_overrides("2a1b", profile=args["profile"], revision=args["revision"] or None, **overrides)
    except ValueError as err:
        raise SystemExit(f"eama.describe: {err}") from None
    result = describe(args["out"], episodes=args["episodes"], balance=args["balance"], seed=args["seed"], cfg=cfg,
                      limits=args["limits"], overrides=overrides)
    if args["json"]:
        Path(args["json"]).parent.mkdir(parents=True, exist_ok=True)
        Path(args["json"]).write_text(json.dumps(result, indent=2, default=str))
    return result


if __name__ == "__main__":
    main()
