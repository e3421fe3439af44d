"""`python -m eama.attribute checkpoint=PATH team=ants mode=aggregate episodes=64 keep_every=10 ...`

The key=value command line of the attribution pipeline (eama.attribution.pipeline: the options
are the fields of its AttributionConfig, the modes single / case / aggregate are documented
there and in docs/attribution.md). Parses the options, builds the config (a bad option stops
with one line naming it, before the checkpoint is read), runs, prints the summary.
Writes OUT/attribution_<mode>.npz (arrays + JSON meta), figures (PNG), summary.txt, meta.json.
"""
from __future__ import annotations

import sys

from eama.attribution.pipeline import MODE_DEFAULTS, AttributionConfig, AttributionError  # noqa: F401

DEFAULTS = AttributionConfig.defaults()  # every key=value option and its default
TYPES = {"episodes": int, "keep_every": int, "max_samples": int}  # None defaults: the mode's value


def config(options: dict) -> AttributionConfig:
    """An AttributionConfig from option values; a bad one is a one-line SystemExit."""
    try:
        return AttributionConfig.from_dict(options)
    except AttributionError as err:
        raise SystemExit(str(err)) from None


def resolve(options: dict) -> dict:
    """The resolved options as a dict (mode defaults filled in, `mode_defaults_used` listed)."""
    return config(options).to_dict()


def run(options: dict, samples=None):
    """The command line's run on a dict of options: (arrays, meta, out_dir). Option and step errors
    are one-line SystemExits; see eama.attribution.pipeline.run for the library call."""
    from eama.attribution import pipeline
    cfg = config(options)
    try:
        cfg.require_checkpoint()
        return tuple(pipeline.run(cfg, samples))
    except AttributionError as err:
        raise SystemExit(str(err)) from None


def main(argv: list[str] | None = None) -> None:
    from eama.storage.checkpoint import CheckpointError
    from eama.utils.cli import parse_overrides
    options = parse_overrides(list(sys.argv[1:] if argv is None else argv), DEFAULTS, TYPES, prog="eama.attribute",
                              doc=__doc__.split("\n\n")[0], plugins=True)
    try:
        arrays, meta, out = run(options)
    except (CheckpointError, ValueError) as err:  # ValueError: a team that is not a MAT
        raise SystemExit(f"eama.attribute: {err}") from None
    print((out / "summary.txt").read_text())
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
