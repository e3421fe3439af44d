"""The paper's claims measured on study runs, for the report (eama/analysis/report.py): per claim eama's number
over seeds (mean, 95% interval, the verdict by the mean and over the whole interval), the deterministic
evaluation beside a win rate, frames and CPU-hours (labelled by kind: eama/analysis/data.py cpu_text).
Verdict rules: eama/analysis/claims.py and docs/studies.md."""
from __future__ import annotations

from typing import Any

import numpy as np

from eama.analysis.claims import CLAIMS, budget_note, judge, judge_interval, paper_text
from eama.analysis.data import RATE_DIFF_RANGE, RATE_RANGE, RunData, Study, cpu_parts, cpu_text, diff_ci, mean_ci


def _run_value(r: RunData, metric: str, stage1: str = "stage1") -> float:
    """The claim's quantity in one run; `stage1`: the stage-1 series it reads (stage1_public: the public
    code's accounting)."""
    if metric == "stage1_reward":
        return r.final(stage1)
    if metric == "stage1_rise":
        return r.final(stage1) - r.first(stage1)
    if metric == "stage1_peak":
        return r.peak(stage1)
    if metric == "stage2_win_rate":
        return r.final("stage2")
    raise ValueError(f"unknown claim metric {metric!r}")


def _public(c, runs: list[RunData], others: list[RunData] | None) -> dict[str, Any] | None:
    """A stage-1 claim's number in the public code's accounting (the sum the authors' logs show,
    docs/environment.md row 28), judged by the same rule: when every run of it logged that sum."""
    if not all(np.array_equal(r.stage1_public[0], r.stage1[0]) and len(r.stage1[0]) for r in runs + (others or [])):
        return None  # not logged, or over part of stage 1 only (a run resumed across the commit that added it)
    a = [_run_value(r, c.metric, "stage1_public") for r in runs]
    if others:
        m, lo, hi, n = diff_ci(a, [_run_value(r, c.metric, "stage1_public") for r in others])
    else:
        m, lo, hi, n = mean_ci(a)
    return {"value": m, "lo": lo, "hi": hi, "seeds": n, "by_numbers": judge(c, m), "ci_verdict": judge_interval(c, lo, hi)}


def evaluate_claims(studies: list[Study], judge_any_budget: bool = False) -> list[dict[str, Any]]:
    index = {(s.scenario, s.name): s for s in studies}
    rows = []
    for c in CLAIMS:
        st = index.get((c.scenario, c.study))
        row: dict[str, Any] = {"id": c.id, "figure": c.figure, "scenario": c.scenario, "study": c.study,
                               "subject": c.subject, "other": c.other, "metric": c.metric, "paper": paper_text(c),
                               "text": c.text}
        if st is None:
            continue  # this study / scenario was not part of the report
        subj = st.by_label(c.subject)
        oth = st.by_label(c.other) if c.other else None
        runs = (subj.runs if subj else []) + (oth.runs if oth else [])
        if subj is None or not subj.runs or (c.other and (oth is None or not oth.runs)):
            row.update(value=float("nan"), lo=float("nan"), hi=float("nan"), seeds=0, verdict="not comparable",
                       note="no finished runs of " + (c.subject if not (subj and subj.runs) else c.other))
            rows.append(row)
            continue
        a = [_run_value(r, c.metric) for r in subj.runs]
        rate = c.metric == "stage2_win_rate"
        if c.other:
            b = [_run_value(r, c.metric) for r in oth.runs]
            m, lo, hi, n = diff_ci(a, b, RATE_DIFF_RANGE if rate else None)
        else:
            m, lo, hi, n = mean_ci(a, RATE_RANGE if rate else None)
        by_numbers = judge(c, m)
        row["by_numbers"] = by_numbers
        row["ci_verdict"] = judge_interval(c, lo, hi)
        note = budget_note([(r.frames, r.epochs) for r in runs])
        verdict = by_numbers if (note is None or judge_any_budget) else "not comparable"
        if c.metric == "stage2_win_rate":  # the deterministic evaluation beside the training-time rate
            row["eval"] = eval_text(subj.runs) + (f" vs {eval_text(oth.runs)}" if oth is not None else "")
        if c.metric.startswith("stage1"):
            row["public"] = _public(c, subj.runs, oth.runs if oth is not None else None)
        row["values"] = a  # per seed, for the claims figure (a difference's seeds are not paired: its mean only)
        row["other_values"] = b if c.other else []  # for a difference's change between budgets (trend.py)
        row.update(value=m, lo=lo, hi=hi, seeds=n, verdict=verdict,
                   note=(f"{note}; by the numbers: {by_numbers}" if note else ""), budget_note=note,
                   frames=sum(r.frames for r in runs), frames_per_run=sum(r.frames for r in runs) / len(runs),
                   cpu=cpu_parts(runs), cpu_text=cpu_text(runs),  # measured and wall-x-cores hours apart
                   runs=[r.name for r in runs])
        rows.append(row)
    return rows


def eval_text(runs: list[RunData]) -> str:
    """Wins of the runs' last deterministic evaluation pooled over seeds: 'rate [Wilson 95%] (k/n)'."""
    from eama.utils.stats import wilson_interval

    ev = [r for r in runs if r.eval_episodes]
    k, n = sum(r.eval_wins for r in ev), sum(r.eval_episodes for r in ev)
    if not n:
        return "-"
    lo, hi = wilson_interval(k, n)
    return f"{k / n:.2f} [{lo:.2f}, {hi:.2f}] ({k}/{n})"


__all__ = ["evaluate_claims", "eval_text"]
