"""The claims beside other measurements of them, for the report (eama/analysis/report.py): an earlier
campaign's numbers (its committed report.json: `baseline=`), and the same claims at other budgets (`trend=`
folders, or studies of one name and scenario at several budgets among the report's paths).

A claim's budget trend: its number at each budget (frames per run), mean over seeds with a 95% interval,
and whether it moves towards the paper's number from the smallest budget to the largest. The change
(largest minus smallest; of a difference claim, the change of the difference) gets a 95% Welch interval
over the seeds of every group (eama/analysis/stats.py linear_ci); towards the paper's number means
towards the values the paper's number accepts (eama/analysis/claims.py accepted):

- "towards the paper's number": the whole interval of the change points that way;
- "away from the paper's number": the whole interval points the other way;
- "no clear move (the change's interval holds 0)";
- "overshoots the paper's values": the change points that way but carries the mean past all of them;
- with one seed at a budget (no interval), the same words by the means, "(means only)";
- a number the paper's accepts at the smallest budget: "agrees at both" or "leaves the paper's values".
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from eama.analysis.claims import CLAIMS, accepted, judge
from eama.analysis.data import ReportError, Study
from eama.analysis.stats import linear_ci

KEY = ("id", "scenario", "study", "subject", "other")  # one claims-table row (attribution: one per run)


def _key(row: dict[str, Any]) -> tuple:
    return tuple(row.get(k) for k in KEY)


def _num(x) -> float:
    return float("nan") if x is None else float(x)


# ------------------------------------------------------------------ baseline
def find_baseline(path: str | Path) -> Path:
    """The report.json a baseline= names: the file itself, <folder>/report.json or <folder>/report/report.json."""
    p = Path(path)
    for c in ([p] if p.is_file() else [p / "report.json", p / "report" / "report.json"]):
        if c.is_file():
            return c
    raise ReportError(f"baseline={str(path)!r} holds no report.json (looked at {p / 'report.json'} and "
                      f"{p / 'report' / 'report.json'}); give a campaign folder, its report folder or a report.json")


def baseline_label(report_json: Path) -> str:
    """A baseline's name in the table: its campaign folder (the report folder's parent when it is 'report')."""
    folder = report_json.parent
    return folder.parent.name if folder.name == "report" else folder.name


def attach_baseline(rows: list[dict[str, Any]], path: str | Path) -> dict[str, Any]:
    """Each row's counterpart in the baseline report as row["baseline"] ({value, lo, hi, seeds, ci_verdict,
    by_numbers, change}), None where the baseline has none; returns {"label", "report", "matched"}."""
    report_json = find_baseline(path)
    try:
        doc = json.loads(report_json.read_text())
        old = {_key(r): r for r in doc["claims"]}
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ReportError(f"baseline {str(report_json)!r} is not a report.json of eama.report ({err})") from None
    matched = 0
    for row in rows:
        o = old.get(_key(row))
        if o is None or not o.get("seeds"):
            row["baseline"] = None
            continue
        matched += 1
        row["baseline"] = {"value": _num(o.get("value")), "lo": _num(o.get("lo")), "hi": _num(o.get("hi")),
                           "seeds": o.get("seeds"), "ci_verdict": o.get("ci_verdict", "-"),
                           "by_numbers": o.get("by_numbers"),
                           "change": _num(row.get("value")) - _num(o.get("value"))}
    return {"label": baseline_label(report_json), "report": str(report_json), "matched": matched}


# ------------------------------------------------------------------ budgets
def study_budget(study: Study) -> float:
    """Frames per run of a study's finished runs (their median: one study, one budget)."""
    frames = sorted(r.frames for c in study.conditions for r in c.runs)
    return float(frames[len(frames) // 2]) if frames else 0.0


def split_by_budget(studies: list[Study]) -> tuple[list[Study], list[Study]]:
    """(main, others): where one study of one scenario was given at several budgets, the smallest budget's
    stays in the main table and the others feed the trend; every other study is main. The same study of
    one scenario in two folders at one budget is an error (which would the table show?); one folder
    given twice counts once."""
    main: dict[tuple[str, str], Study] = {}
    others = []
    for s in sorted(studies, key=study_budget):
        key = (s.scenario, s.name)
        if key not in main:
            main[key] = s
        elif study_budget(main[key]) != study_budget(s):
            others.append(s)
        elif Path(main[key].folder).resolve() != Path(s.folder).resolve():
            raise ReportError(f"study {s.name}/{s.scenario} is given twice at one budget "
                              f"({study_budget(s):,.0f} frames per run): {main[key].folder} and {s.folder}; "
                              "give one of them (or merge their runs into one study root)")
    kept = {id(m) for m in main.values()}
    return [s for s in studies if id(s) in kept], others


def _point(row: dict[str, Any]) -> dict[str, Any]:
    return {k: row.get(k) for k in ("frames_per_run", "value", "lo", "hi", "seeds", "values", "other_values")}


def movement(claim, first: dict[str, Any], last: dict[str, Any]) -> tuple[str, list[float]]:
    """(words, [change, lo, hi]) of a claim's number from the `first` budget's point to the `last` one's.

    The side the accepted values lie on is judged from the first mean (at an open claim's bound, which
    that claim does not accept, they lie beyond it). A change that carries the mean past every accepted
    value, to the other side, is no move towards them: "overshoots the paper's values"."""
    groups = [(1.0, last["values"]), (-1.0, first["values"])]
    if claim.other:
        groups += [(-1.0, last["other_values"]), (1.0, first["other_values"])]
    ch, lo, hi, _ = linear_ci(groups)
    means_only = math.isnan(lo)  # one seed at a budget: the words by the change of the means alone
    if judge(claim, first["value"]) == "agree":
        if judge(claim, last["value"]) == "agree":
            return "agrees at both", [ch, lo, hi]
        if not means_only and lo <= 0 <= hi:  # a mean outside, but a change that may be none
            return "no clear move (the change's interval holds 0)", [ch, lo, hi]
        return "leaves the paper's values" + (" (means only)" if means_only else ""), [ch, lo, hi]
    a, b, _ = accepted(claim)
    side = 1.0 if first["value"] <= a else -1.0  # the accepted values lie above (+1) or below (-1)
    past = last["value"] > b if side > 0 else last["value"] < a  # beyond all of them, on the other side
    low, high = (ch, ch) if means_only else (lo, hi)
    if side * low > 0 and side * high > 0:
        words = "overshoots the paper's values" if past else "towards the paper's number"
    elif side * low < 0 and side * high < 0:
        words = "away from the paper's number"
    else:
        words = "no clear move" + ("" if means_only else " (the change's interval holds 0)")
    return words + (" (means only)" if means_only else ""), [ch, lo, hi]


def attach_trend(rows: list[dict[str, Any]], other_rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """For each measured row with counterparts at other budgets (rows of the same claim evaluated on
    other studies), row["trend"] = {"points": [...by frames per run], "move", "change"}; returns the trends
    ({"id", "scenario", "points", "move", "change"}) for the figure."""
    by_id = {c.id: c for c in CLAIMS}
    others: dict[tuple, list[dict[str, Any]]] = {}
    for r in other_rows:
        if r.get("seeds") and r.get("frames_per_run"):
            others.setdefault(_key(r), []).append(r)
    trends = []
    for row in rows:
        if not row.get("seeds") or row["id"] not in by_id or _key(row) not in others:
            continue
        pts = sorted([_point(row)] + [_point(r) for r in others[_key(row)]], key=lambda p: p["frames_per_run"])
        move, change = movement(by_id[row["id"]], pts[0], pts[-1])
        row["trend"] = {"points": pts, "move": move, "change": change}
        trends.append({"id": row["id"], "scenario": row["scenario"], **row["trend"]})
    return trends


__all__ = ["attach_baseline", "attach_trend", "baseline_label", "find_baseline", "movement", "split_by_budget",
           "study_budget"]
