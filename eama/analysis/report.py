"""The paper's study figures and a claims table from study runs, for `python -m eama.report` (eama/report.py).

What it writes: eama/report.py (the command).

The stage-1 quantity is the stage-1 reward per agent and episode measured for every team
(eama/evaluation/probes.py), so curriculum and non-curriculum ants are on one scale, as in the paper's figures;
the stage-1 window of a non-curriculum run is its first stage1_fraction of epochs (the paper's first
1000 of 2000). The parts: eama/analysis/verdicts.py (claims), trend.py (baseline and budgets), figures.py,
markdown.py. Verdict rules: eama/analysis/claims.py and docs/studies.md.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

from eama.analysis.data import RATE_RANGE, NoRunsYet, RunData, Study, cpu_parts, cpu_text, load_study, mean_ci
from eama.analysis.figures import plot_claims, plot_panels, plot_trend
from eama.analysis.markdown import dirty as _dirty
from eama.analysis.markdown import render
from eama.analysis.trend import attach_baseline, attach_trend, split_by_budget
from eama.analysis.verdicts import _run_value, eval_text, evaluate_claims
from eama.utils.cli import json_safe

STUDY_ORDER = ("curriculum_ablation", "curriculum_robustness", "arch_ablation", "arch_robustness")
__all__ = ["STUDY_ORDER", "_dirty", "_run_value", "merge_shared", "plot_claims", "plot_panels", "report", "unfinished_runs",
           "write_report"]


def _shown(p: Path) -> str:
    """`p` relative to the working directory when under it: the report is committed, its machine's paths are not."""
    try:
        return str(Path(p).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def _unfinished_entry(study: str, scenario: str, condition: str, run: Path) -> dict[str, Any]:
    from eama.studies.progress import run_state

    st = run_state(run)
    return {"study": study, "scenario": scenario, "condition": condition, "run": run.name, "folder": _shown(run),
            "state": st["state"], "epoch": st.get("epoch", 0), "epochs": st.get("epochs")}


def merge_shared(entries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One entry per run folder: a pool run shared by several studies is listed once, its `roles` naming
    each "<study>/<scenario>, <condition>" it serves (study and condition: the first one met)."""
    out: dict[str, dict[str, Any]] = {}
    for u in entries:
        role = f"{u['study']}/{u['scenario']}, {u['condition']}"
        seen = out.setdefault(u["folder"], {**u, "roles": []})
        if role not in seen["roles"]:
            seen["roles"].append(role)
    return list(out.values())


def unfinished_runs(studies: list[Study]) -> list[dict[str, Any]]:
    """The runs left out of the report, each with how far it trained (eama.status reads it)."""
    return [_unfinished_entry(s.name, s.scenario, c.label, p) for s in studies for c in s.conditions for p in c.unfinished]


# ------------------------------------------------------------------ the report's parts
def _ordered(studies: list[Study], scenario: str) -> list[Study]:
    order = {n: i for i, n in enumerate(STUDY_ORDER)}
    return sorted((s for s in studies if s.scenario == scenario), key=lambda s: (order.get(s.name, 99), s.name))


def _summary(studies: list[Study]) -> dict[str, Any]:
    """What the header says: scenarios, experiment sizes, runs, frames, CPU-hours by kind, commits."""
    runs: dict[Path, RunData] = {r.path.resolve(): r for s in studies for c in s.conditions for r in c.runs}
    commits: dict[str, tuple[bool, list[str]]] = {}  # commit -> (any run dirty, what made them so)
    for r in sorted(runs.values(), key=lambda r: str(r.path)):
        c = r.code.get("commit") or "unknown"
        d, changes = commits.get(c, (False, []))
        commits[c] = (d or bool(r.code.get("dirty")), changes + [x for x in r.code.get("changes") or () if x not in changes])
    return {"scenarios": sorted({s.scenario for s in studies}), "experiments": sorted({s.experiment for s in studies}),
            "runs": len(runs), "frames": sum(r.frames for r in runs.values()), "cpu": cpu_parts(list(runs.values())),
            "commits": [[c, d, ch] for c, (d, ch) in sorted(commits.items())]}


def _conditions(studies: list[Study]) -> list[dict[str, Any]]:
    from eama.evaluation.formation import METRICS, RANGES

    table = []
    for s in studies:
        for c in s.conditions:
            ev = [r for r in c.runs if r.eval_episodes]
            table.append({"scenario": s.scenario, "study": s.name, "condition": c.label, "matchup": c.matchup,
                          "seeds": [r.seed for r in c.runs], "stage1_reward": mean_ci([r.final("stage1") for r in c.runs]),
                          "train_win_rate": mean_ci([r.final("stage2") for r in c.runs], RATE_RANGE),
                          "eval_wins": sum(r.eval_wins for r in ev), "eval_episodes": sum(r.eval_episodes for r in ev),
                          "eval_text": eval_text(c.runs), "frames": sum(r.frames for r in c.runs),
                          "cpu": cpu_parts(c.runs), "cpu_text": cpu_text(c.runs),
                          "formation": {m: mean_ci([r.formation.get(m, float("nan")) for r in c.runs], RANGES[m])
                                        for m in (*METRICS, "joint_pushes")}})
    return table


def _claims(studies: list[Study], others: list[Study], judge_any_budget: bool, baseline: str | None,
            out: Path, files: dict[str, str]) -> tuple[list[dict[str, Any]], dict | None, list[dict[str, Any]]]:
    """(claims rows, baseline info, trends); draws the claims and trend figures into `out` (`files`)."""
    from eama.analysis.attribution_claims import claim_rows  # Sections 5.4-5.5, from <root>/attribution/ outputs

    claims = evaluate_claims(studies, judge_any_budget)
    trends = attach_trend(claims, evaluate_claims(others, judge_any_budget)) if others else []
    for scen in sorted({s.scenario for s in studies}):
        for key, made in ((f"claims_{scen}", plot_claims(claims, scen, out / f"claims_{scen}.png")),
                          (f"trend_{scen}", plot_trend(trends, scen, out / f"trend_{scen}.png"))):
            if made:
                files[key] = str(made)
    claims += claim_rows(sorted({s.folder.parent.parent for s in studies}, key=str), judge_any_budget)
    base = attach_baseline(claims, baseline) if baseline else None
    return claims, base, trends


def _relative(doc: dict[str, Any], out: Path) -> dict[str, Any]:
    """The document as report.json keeps it: its paths relative to `out`, where the file lies."""
    def rel(p):
        return p if p is None else os.path.relpath(Path(p).resolve(), out.resolve())

    return {**doc, "files": {k: rel(v) for k, v in doc["files"].items()},
            "studies": [{**s, "folder": rel(s["folder"])} for s in doc["studies"]],
            "unfinished": [{**u, "folder": rel(u["folder"])} for u in doc["unfinished"]],
            "empty": [rel(f) for f in doc["empty"]],
            "baseline": doc["baseline"] and {**doc["baseline"], "report": rel(doc["baseline"]["report"])},
            "claims": [{**c, "output": rel(c["output"])} if "output" in c else c for c in doc["claims"]]}


def write_report(studies: list[Study], out: Path, judge_any_budget: bool = False,
                 smooth_window: int | None = None, empty: list[str] = (), in_flight: list[dict[str, Any]] = (),
                 baseline: str | None = None, others: list[Study] = ()) -> dict[str, Any]:
    """report.md/report.json and the figures into `out`; `empty`: study folders left out for having no finished
    run yet; `in_flight`: their started runs (entries of `unfinished_runs`), listed with the other unfinished ones;
    `baseline`: an earlier report (trend.find_baseline); `others`: the same studies at other budgets."""
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, str] = {}
    for scen in sorted({s.scenario for s in studies}):
        sts = _ordered(studies, scen)
        files[f"stage1_{scen}"] = str(plot_panels(sts, "stage1", out / f"stage1_reward_{scen}.png", smooth_window))
        files[f"stage2_{scen}"] = str(plot_panels(sts, "stage2", out / f"stage2_win_rate_{scen}.png", smooth_window))
    claims, base, trends = _claims(studies, list(others), judge_any_budget, baseline, out, files)
    doc = {"studies": [{"name": s.name, "scenario": s.scenario, "folder": _shown(s.folder)} for s in studies],
           "summary": _summary(studies), "claims": claims, "conditions": _conditions(studies),
           "unfinished": merge_shared(unfinished_runs(studies) + list(in_flight)), "empty": [_shown(f) for f in empty],
           "baseline": base, "trend": trends, "files": files}
    (out / "report.md").write_text(render(doc))
    files["report"] = str(out / "report.md")
    files["json"] = str(out / "report.json")
    # strict JSON: an undefined number (an interval over one seed, a claim with no runs) is null
    (out / "report.json").write_text(json.dumps(json_safe(_relative(doc, out)), indent=1, default=str, allow_nan=False))
    return doc


# ------------------------------------------------------------------ the command
def _load(folders: list[Path], alone: bool) -> tuple[list[Study], list[tuple[Path, NoRunsYet]]]:
    """The study folders' studies, and those with no finished run yet (an error when `alone`: a single study
    folder named by itself)."""
    studies, empty = [], []
    for f in folders:
        try:
            studies.append(load_study(f))
        except NoRunsYet as err:
            if alone:
                raise
            empty.append((f, err))
    return studies, empty


def report(paths: list[str | Path], out: str | Path | None = None, judge_any_budget: bool = False,
           smooth_window: int | None = None, baseline: str | None = None,
           trend: list[str | Path] = ()) -> dict[str, Any]:
    """The report of the studies under `paths` (study folders or roots) into `out`. A root whose studies
    have no finished run yet (a campaign in flight) is reported with its runs listed and no claims; a single
    study folder without one is an error (NoRunsYet). `trend`: folders of the same studies at other budgets."""
    from eama.studies.folders import STUDY_FILE
    from eama.studies.sweep import find_study_folders

    folders = find_study_folders(paths)
    alone = len(folders) == 1 and len(paths) == 1 and (Path(paths[0]) / STUDY_FILE).is_file()
    studies, empty = _load(folders, alone)
    if not studies and not any(err.in_flight for _, err in empty):
        raise empty[0][1]  # nothing has even started: say so for the first
    for f, err in empty:  # a campaign in progress: its later studies have no finished run yet
        print(f"eama.report: {f} has no finished run yet ({len(err.in_flight)} started); left out", file=sys.stderr)
    studies, others = split_by_budget(studies)
    if trend:
        more, waiting = _load(find_study_folders(trend), False)
        others += more
        for f, err in waiting:  # a budget arm in flight: no trend from it yet, and said
            print(f"eama.report: trend {f} has no finished run yet ({len(err.in_flight)} started); no trend from it",
                  file=sys.stderr)
    in_flight = [_unfinished_entry(*entry) for _, err in empty for entry in err.in_flight]
    out = Path(out) if out else Path("reports") / Path(paths[0]).resolve().name
    return write_report(studies, out, judge_any_budget, smooth_window, empty=[str(f) for f, _ in empty],
                        in_flight=in_flight, baseline=baseline, others=others)
