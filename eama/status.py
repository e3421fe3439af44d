"""`python -m eama.status paths=<study root or folders> [seeds=0,1,2]`: where a campaign stands.

For every study folder (eama/studies/sweep.py) under the paths, one row per condition and one column
per seed: `done`, `412/800 running ~40 min left` (another process holds the run's lock),
`412/800 stopped` (an unfinished run nobody is working on: the same sweep command resumes it) or `-`
(not started). Seeds are those of the runs found, plus `seeds=`. Reads only config.json and the
metrics (the epoch timings); never creates, locks or changes anything (a run's lock is asked about
with F_GETLK, not taken).

    python -m eama.status paths=studies/laptop seeds=0,1,2
"""
from __future__ import annotations

import sys

from eama.studies.folders import StudyError
from eama.studies.progress import campaign_status, format_status
from eama.utils.cli import STRINGS, parse_overrides, signature_defaults

# the library's defaults (eama.studies.progress.campaign_status)
DEFAULTS = {"paths": [], **signature_defaults(campaign_status)}
HELP = {"paths": "a study root (studies/laptop), study folders, or a study (comma-separated)",
        "seeds": "seeds the campaign will run, e.g. 0,1,2 (columns even before a run starts)"}


def main(argv: list[str] | None = None) -> list[dict]:
    args = parse_overrides(list(sys.argv[1:] if argv is None else argv), DEFAULTS, {"paths": STRINGS}, prog="eama.status",
                           helps=HELP, doc=__doc__.split("\n\n")[0])
    if not args["paths"]:
        raise SystemExit("eama.status: give paths=<study root or study folders>, e.g. paths=studies/laptop")
    try:
        entries = campaign_status(args["paths"], args["seeds"])
    except StudyError as err:
        raise SystemExit(f"eama.status: {err}") from None
    print(format_status(entries))
    return entries


if __name__ == "__main__":
    main()
