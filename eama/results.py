"""`python -m eama.results root=<study root> dest=<folder>`: copy what the report and cross-play need
into a folder for git.

Finished runs only (metrics as metrics.csv.gz, config, provenance, summary, figures; final weights
without optimiser states for the runs `weights=` names), the studies' study.json and the attribution
outputs, every path relative and naming only what was exported; `unfinished=true` also copies unfinished
runs whole, to resume them elsewhere. Re-exporting is safe: a later checkpoint already in `dest` is kept,
runs trained again replace theirs.

    python -m eama.results root=studies/laptop-r2 dest=experiments/laptop-r2
    python -m eama.results root=studies/laptop-r2 dest=experiments/laptop-r2 weights=mat-cur_vs_mat-cur-s0 case_stage3=false
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from eama.studies.export import export
from eama.utils.cli import STRINGS, parse_overrides, signature_defaults

# the library's defaults (eama.studies.export.export)
DEFAULTS = {"root": "", "dest": "", **signature_defaults(export)}
HELP = {"root": "a study root (studies/laptop)", "dest": "where to copy (experiments/<campaign>)",
        "unfinished": "also copy unfinished runs with a checkpoint, whole, to resume them elsewhere",
        "weights": "whose final weights to copy: none, all, or run names (mat-cur_vs_mat-cur-s0, runs/3a2b/<run>)",
        "case_stage3": "copy a case attribution's Stage-3 arrays (2.5 MB at 3 vs 2; no report claim reads them)",
        "attribution": "which attribution outputs to copy: all, final (<mode>/, the report's; not <mode>@<checkpoint>/), none"}


def main(argv: list[str] | None = None) -> dict:
    args = parse_overrides(list(sys.argv[1:] if argv is None else argv), DEFAULTS, {"weights": STRINGS},
                           prog="eama.results", helps=HELP, doc=__doc__.split("\n\n")[0])
    weights = [args["weights"]] if isinstance(args["weights"], str) else args["weights"]  # the library's "none"
    if not args["root"] or not args["dest"]:
        raise SystemExit("eama.results: give root=<study root> dest=<folder>, e.g. root=studies/laptop dest=experiments/laptop")
    try:
        out = export(args["root"], args["dest"], unfinished=args["unfinished"], weights=weights,
                     case_stage3=args["case_stage3"], attribution=args["attribution"])
    except ValueError as err:
        raise SystemExit(f"eama.results: {err}") from None
    left = [r for r in out["unfinished"] if r not in out["in_flight"]]
    print(f"exported {len(out['exported'])} finished run(s) to {args['dest']}"
          + (f", and {len(out['in_flight'])} unfinished one(s) whole, to resume: {out['in_flight']}" if out["in_flight"] else "")
          + f"; {len(left)} unfinished left out: {left or 'none'}", file=sys.stderr)
    if out["without_weights"]:
        absent = [r for r in out["without_weights"] if not (Path(args["dest"]) / r / "summary.json").is_file()]
        print(f"left as {args['dest']} has them: {out['without_weights']} (finished, without checkpoints/last.pt in "
              f"{args['root']}, as an export's copy is)"
              + (f"; {args['dest']} holds no copy of {absent}: give each its checkpoints/last.pt in {args['root']} "
                 "to export it" if absent else ""), file=sys.stderr)
    if out["behind"]:
        print(f"left as they are: {out['behind']} ({args['dest']} holds a later checkpoint of each)", file=sys.stderr)
    if out["replaced"]:
        print(f"replaced earlier exports of runs trained again: {out['replaced']}", file=sys.stderr)
    if out["weights_removed"]:
        print(f"removed checkpoints earlier exports left that weights={','.join(weights)} (and the attribution "
              f"outputs exported) no longer ask for: {out['weights_removed']} (git history keeps them)", file=sys.stderr)
    if out["arrays_left_out"]:
        print(f"exported without their Stage-3 arrays (case_stage3=false; {args['root']} keeps them): "
              f"{out['arrays_left_out']}", file=sys.stderr)
    if out["attribution_removed"]:
        print(f"removed the attribution outputs earlier exports left that attribution={args['attribution']} does not "
              f"copy (git history keeps them): {out['attribution_removed']}", file=sys.stderr)
    if out["broken"]:
        print(f"not exported, damaged (each file named above): {out['broken']}", file=sys.stderr)
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
