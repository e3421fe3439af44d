"""`python -m eama.report paths=<study folders...>`: the paper's study figures and a claims table from study runs.

    python -m eama.report paths=studies/laptop                    # every study and scenario under a root
    python -m eama.report paths=studies/laptop/arch_ablation/3a2b,studies/laptop/arch_robustness/3a2b out=reports/arch
    python -m eama.report paths=experiments/laptop-r2 baseline=experiments/laptop-r1 trend=experiments/laptop-r2-4x

Writes into out= (default reports/<name of the first folder>):

    stage1_reward_<scenario>.png    Figure 5 / 12 / 14 layout: the ants' stage-1 reward over the stage-1 epochs,
                                    one panel per study, mean over seeds with a 95% t-interval band
    stage2_win_rate_<scenario>.png  Figure 6 / 13 / 15 layout: the ants' training win rate over the stage-2 epochs
    claims_<scenario>.png           the claims as a picture: the values the paper's number accepts, eama's mean,
                                    95% interval and seeds
    trend_<scenario>.png            with other budgets (trend=): each claim's number against frames per run
    report.md                       the claims table (the verdict over the whole interval first; an earlier
                                    campaign's numbers beside them with baseline=; the budget trend with
                                    trend=), final numbers per condition with deterministic evaluation (Wilson
                                    95%), formation metrics (docs/formation.md), unfinished runs
    report.json                     the same numbers, machine-readable (paths relative to `out`)

The stage-1 quantity is the stage-1 reward per agent and episode measured for every team
(eama/evaluation/probes.py), so curriculum and non-curriculum ants are on one scale, as in the paper's figures;
the stage-1 window of a non-curriculum run is its first stage1_fraction of epochs (the paper's first
1000 of 2000). Verdict rules: eama/analysis/claims.py and docs/studies.md.
"""
from __future__ import annotations

import sys

from eama.analysis.data import ReportError
from eama.analysis.markdown import table_verdict
from eama.analysis.report import report
from eama.studies.folders import StudyError
from eama.utils.cli import STRINGS, parse_overrides, signature_defaults

# the library's defaults (eama.analysis.report.report; None shown as empty), smooth_window spelt `smooth`
DEFAULTS = {"paths": [], **signature_defaults(report, {"smooth_window": "smooth"})}
HELP = {"paths": "study folders (<root>/<study>/<scenario>), a study, or a study root (comma-separated)",
        "baseline": "an earlier campaign's report (its folder, report folder or report.json): its numbers beside these",
        "trend": "the same studies at other budgets (study roots or folders, comma-separated): each claim against frames",
        "out": "output folder (empty: reports/<name of the first folder>)",
        "smooth": "moving-average window in epochs (empty: 2% of a window)",
        "judge_any_budget": "give agree/disagree even for runs at another budget than the paper's"}


def main(argv: list[str] | None = None) -> dict:
    args = parse_overrides(list(sys.argv[1:] if argv is None else argv), DEFAULTS, {"paths": STRINGS, "trend": STRINGS, "smooth": int},
                           prog="eama.report", helps=HELP, doc=__doc__.split("\n\n")[0], plugins=True)
    if not args["paths"]:
        raise SystemExit("eama.report: give paths=<study folders or a study root>, e.g. paths=studies/laptop")
    if args["smooth"] != "" and args["smooth"] < 1:
        raise SystemExit(f"eama.report: smooth={args['smooth']} must be >= 1 (left out: 2% of a window)")
    try:
        doc = report(args["paths"], args["out"] or None, args["judge_any_budget"], args["smooth"] if args["smooth"] != "" else None,
                     baseline=args["baseline"] or None, trend=args["trend"])
    except (ReportError, StudyError) as err:
        raise SystemExit(f"eama.report: {err}") from None
    for k, v in doc["files"].items():
        print(f"{k:16s} {v}")
    verdicts = [table_verdict(c) for c in doc["claims"]]
    counts = ", ".join(f"{v} {verdicts.count(v)}" for v in sorted(set(verdicts)))
    print((f"claims: {len(verdicts)} ({counts}; the verdict over the whole interval)" if verdicts else "claims: none yet")
          + (f"; {len(doc['unfinished'])} unfinished run(s) listed" if doc["unfinished"] else ""))
    return doc


if __name__ == "__main__":
    main()
