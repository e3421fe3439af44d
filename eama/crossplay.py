"""`python -m eama.crossplay paths=<runs or study folders...>`: every final ants policy against every final bugs policy.

    python -m eama.crossplay paths=studies/laptop/arch_ablation/3a2b,studies/laptop/arch_robustness/3a2b
    python -m eama.crossplay paths=studies/laptop scenario=3a2b episodes=64 out=reports/crossplay_3a2b
    python -m eama.crossplay paths=runs/A,runs/B sampled=true # sampled actions instead of the means

Policies are the final checkpoints (checkpoints/last.pt) of finished runs (summary.json); a run
shared by several study folders is played once. All runs must be of one scenario and one arena.

Incremental (a pairing already in out='s crossplay.json, played with the same settings by the same
two policies, is kept; `fresh=true` plays every pairing) and batched by policy, not by pairing:
eama/analysis/crossplay.py says how. Writes, into out=:

    crossplay.json / crossplay.csv      per pairing: wins, draws, losses, ants win rate, Wilson 95% CI
    crossplay_matrix.png                ants win rate, ants (rows) x bugs (columns), labelled by config
    ratings.md / ratings.png            Bradley-Terry ratings of all policies on one scale (eama.analysis.ratings)
    robustness.md                       co-trained vs never-met opponents, by ants and bugs configuration
"""
from __future__ import annotations

import sys

from eama.analysis.crossplay import CrossplayError, crossplay
from eama.studies.folders import StudyError
from eama.utils.cli import STRINGS, parse_overrides, require, signature_defaults

# the library's defaults (eama.analysis.crossplay.crossplay), n_boot spelt as the option `bootstrap`
DEFAULTS = {"paths": [], **signature_defaults(crossplay, {"n_boot": "bootstrap"}, skip=("progress", "log"))}
HELP = {"paths": "run folders, study folders (<root>/<study>/<scenario>) or a study root (comma-separated)",
        "out": "output folder", "episodes": "episodes per pairing",
        "envs_per_pairing": "worlds per pairing, at most (the largest divisor of episodes not above it)",
        "max_worlds": "worlds per batched env",
        "seed": "base seed (each batch is seeded from it and its pairings)", "sampled": "sample actions instead of playing the means",
        "scenario": "keep only the runs of this scenario (empty: all, which must be one)",
        "formation": "also measure formations (slower: contacts per step)",
        "bootstrap": "bootstrap resamples for the rating intervals",
        "fresh": "play every pairing, even those out= already holds"}


def main(argv: list[str] | None = None) -> dict:
    args = parse_overrides(list(sys.argv[1:] if argv is None else argv), DEFAULTS, {"paths": STRINGS}, prog="eama.crossplay",
                           helps=HELP, doc=__doc__.split("\n\n")[0], plugins=True)
    if not args["paths"]:
        raise SystemExit("eama.crossplay: give paths=<runs, study folders or a study root>, e.g. paths=studies/laptop")
    require("eama.crossplay", args, minimum={"episodes": 1, "envs_per_pairing": 1, "max_worlds": 1, "bootstrap": 0})
    try:
        res = crossplay(args["paths"], args["out"], args["episodes"], args["envs_per_pairing"], args["max_worlds"], args["seed"],
                        args["sampled"], args["scenario"] or None, args["formation"], args["bootstrap"], fresh=args["fresh"])
    except (CrossplayError, StudyError) as err:
        raise SystemExit(f"eama.crossplay: {err}") from None
    print(f"{res['scenario']}: {len(res['ants'])} ants x {len(res['bugs'])} bugs policies, "
          f"{len(res['records'])} pairings ({res['played']} played, {res['kept']} kept)")
    for k, v in res["files"].items():
        print(f"{k:12s} {v}")
    return res


if __name__ == "__main__":
    main()
