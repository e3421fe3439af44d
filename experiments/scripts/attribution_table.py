"""The aggregate attribution claims of several attribution outputs side by side, as a markdown table:
each ant's strongest Stage-1 logit and eama's number for 8a, 10a-c and 5.5a (the report's definitions,
eama.analysis.attribution_claims). For comparing one run's ants at two checkpoints, or two budgets.

    python -m eama.attribute checkpoint=<run>/checkpoints/stage1.pt team=ants mode=aggregate out=attr/stage1
    python experiments/scripts/attribution_table.py "end of stage 1=attr/stage1" "final=<campaign>/attribution/<run>/aggregate"

Each argument is LABEL=FOLDER (a folder `python -m eama.attribute mode=aggregate` wrote; the label ends at
the first "=") or a folder alone (labelled by its path).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from eama.analysis.attribution_claims import (  # noqa: E402
    ATTRIBUTION_CLAIMS,
    AttributionClaimError,
    check,
    load_output,
    top_logit,
)

CLAIMS = [c for c in ATTRIBUTION_CLAIMS if c.mode == "aggregate"]


def row(folder: Path) -> dict:
    """{"tops": ["w_11", ...] per ant, claim id: eama's number} of one aggregate output."""
    arrays, meta = load_output(folder)
    if meta.get("config", {}).get("mode") != "aggregate":
        raise AttributionClaimError(f"{str(folder)!r} is a {meta.get('config', {}).get('mode')!r} output; "
                                    "the table reads aggregate ones (mode=aggregate)")
    tops = [f"w_{i + 1}{j + 1}" for _, i, j in (top_logit(arrays["stage1"], a) for a in range(int(meta["num_ants"])))]
    return {"tops": tops, **{c.id: check(c, arrays, meta)["value"] for c in CLAIMS if c.scenario == meta["scenario"]}}


def table(outputs: list[tuple[str, Path]]) -> str:
    rows = [(label, row(folder)) for label, folder in outputs]
    ants = max(len(r["tops"]) for _, r in rows)
    ids = [c.id for c in CLAIMS if any(c.id in r for _, r in rows)]
    head = ["output", *(f"Ant{a} top logit" for a in range(ants)), *ids]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, r in rows:
        tops = r["tops"] + ["-"] * (ants - len(r["tops"]))  # a scenario of fewer ants beside one of more
        cells = [label, *tops, *("-" if k not in r else f"{r[k]:g}" for k in ids)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("outputs", nargs="+", help="LABEL=FOLDER or FOLDER: aggregate attribution outputs")
    args = ap.parse_args(argv)
    outputs = []
    for a in args.outputs:
        label, _, folder = (a, "", a) if Path(a).is_dir() or "=" not in a else a.partition("=")  # a folder may hold "="
        if not Path(folder).is_dir():
            ap.error(f"{folder!r} is not a folder (give LABEL=FOLDER, FOLDER an output of python -m eama.attribute)")
        outputs.append((label, Path(folder)))
    try:
        out = table(outputs)
    except AttributionClaimError as err:
        ap.error(str(err))
    print(out)
    return out


if __name__ == "__main__":
    main()
