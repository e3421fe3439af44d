"""`python -m eama.attribute checkpoint=PATH team=ants mode=aggregate episodes=64 keep_every=10 ...`

The key=value command line of the attribution pipeline (eama.attribution.pipeline: the options
are the fields of its AttributionConfig, the modes single / case / aggregate are documented
there and in docs/attribution.md). Parses the options, builds the config (a bad option stops
with one line naming it, before the checkpoint is read), runs, prints the summary.
Writes OUT/attribution_<mode>.npz (arrays + JSON meta), figures (PNG), summary.txt, meta.json.
"""
from __future__ import annotations

import sys

from eama.attribution.options import INT_OPTIONS
from eama.attribution.pipeline import MODE_DEFAULTS, AttributionConfig, AttributionError  # noqa: F401

DEFAULTS = AttributionConfig.defaults()  # every key=value option and its default
TYPES = {"episodes": int, "keep_every": int, "max_samples": int}  # None defaults: the mode's value
HELP = {**{k: why for k, (_, why) in INT_OPTIONS.items()},
        "checkpoint": "an eama-checkpoint-v1 file or a run folder (required)", "team": "the MAT team attributed",
        "mode": "single | case | aggregate (docs/attribution.md)", "rule": "IG quadrature rule (riemann_right, ...)",
        "stage3": "compute Stage 3 (logit features -> observation indices)", "deterministic": "mean actions in the rollout",
        "figures": "draw the heatmaps", "render": "case mode: offscreen MuJoCo frames (MUJOCO_GL=egl)",
        "out": "output folder (empty: attribution_out/<run>[-<checkpoint>]_<team>_<mode>)", "dtype": "float32 or float64",
        "progress": "show progress", "deletion_k": "top-k logits removed by the deletion check (empty: no check)",
        "episodes": "parallel episodes of the rollout (empty: the mode's default)",
        "keep_every": "keep every k-th timestep (empty: the mode's default)",
        "max_samples": "at most this many rows drawn at random, 0: no cap (empty: the mode's default)"}


def config(options: dict) -> AttributionConfig:
    """An AttributionConfig from option values; a bad one is a one-line SystemExit."""
    try:
        return AttributionConfig.from_dict(options)
    except AttributionError as err:
        raise SystemExit(f"eama.attribute: {err}") from None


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
        raise SystemExit(f"eama.attribute: {err}") from None


def main(argv: list[str] | None = None) -> None:
    from eama.storage.checkpoint import CheckpointError
    from eama.utils.cli import parse_overrides
    options = parse_overrides(list(sys.argv[1:] if argv is None else argv), DEFAULTS, TYPES, prog="eama.attribute",
                              helps=HELP, doc=__doc__.split("\n\n")[0], plugins=True)
    try:
        arrays, meta, out = run(options)
    except (CheckpointError, ValueError) as err:  # ValueError: a team that is not a MAT
        raise SystemExit(f"eama.attribute: {err}") from None
    print((out / "summary.txt").read_text())
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
