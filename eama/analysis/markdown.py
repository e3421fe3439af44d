"""report.md from the report's numbers (eama/analysis/report.py builds them; report.json holds the same).

The claims table leads with the verdict over the whole 95% interval (agree / disagree / straddles the
claim's boundary); a budget note that every row shares is said once, above the table. CPU-hours carry
their kind in every table: "measured" (process CPU time) or "<= ... (wall x cores)" (an upper bound).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from eama.training.episode_stats import RECENT

CPU_WORDS = ("CPU-hours: 'measured' is the process CPU time every epoch logs (time/cpu_s); '<= ... (wall x cores)' "
             "is training wall time x the cores the job had, for runs from before the measurement: an upper bound, a "
             "job may use fewer cores than it has; the two are added only where a cell says both.")


def fmt(m, lo=None, hi=None, digits=2) -> str:
    if m is None or (isinstance(m, float) and math.isnan(m)):
        return "-"
    s = f"{m:.{digits}f}"
    if lo is not None and not (isinstance(lo, float) and math.isnan(lo)):
        s += f" [{lo:.{digits}f}, {hi:.{digits}f}]"
    return s


def frames_text(n) -> str:
    return "-" if not n else (f"{n / 1e6:.1f} M" if n >= 1e5 else f"{round(n):,}")


def amount(h: float) -> str:
    return f"{h:.2f} CPU-hours" if h >= 0.01 else f"{h * 3600:.0f} CPU-s"


def cpu_total(parts: dict[str, Any]) -> str:
    """The header's compute line: each kind with its runs, never one sum without its parts."""
    out = []
    if parts.get("n_measured"):
        out.append(f"{amount(parts['measured'])} measured ({parts['n_measured']} runs)")
    if parts.get("n_bound"):
        out.append(f"<= {amount(parts['bound'])} (wall x cores, {parts['n_bound']} runs from before the "
                   "measurement: an upper bound)")
    s = " + ".join(out) or "no CPU-hours counted"
    return s + (f"; {parts['unknown']} run(s) of unknown cores not counted" if parts.get("unknown") else "")


def dirty(d: bool | None, changes: tuple[str, ...]) -> str:
    """' (dirty: <what git status said>)' for a run started from a tree that was not its commit."""
    if not d:
        return ""
    return f" (dirty: {'; '.join(changes[:3])}{'; ...' if len(changes) > 3 else ''})" if changes else " (dirty)"


def header(doc: dict[str, Any]) -> list[str]:
    s = doc["summary"]
    studies = ", ".join(f"{x['name']}/{x['scenario']}" for x in doc["studies"]) or "none with a finished run yet"
    lines = ["# eama study report", "",
             f"Studies: {studies}; experiment size(s): {', '.join(s['experiments']) or '-'}; {s['runs']} finished runs, "
             f"{frames_text(s['frames'])} frames; {cpu_total(s['cpu'])}."]
    if s["commits"]:
        lines.append("Code: " + ", ".join(f"{c[:10] if c != 'unknown' else c}{dirty(d, tuple(ch))}"
                                          for c, d, ch in s["commits"]) + ".")
    lines.append("")
    for scen in s["scenarios"]:
        lines += [f"![stage-1 reward {scen}](stage1_reward_{scen}.png)", "",
                  f"![stage-2 win rate {scen}](stage2_win_rate_{scen}.png)", ""]
    return lines


def table_verdict(c: dict[str, Any]) -> str:
    """The claims table's verdict: over the whole interval, else (one seed) the mean's; "no runs yet"."""
    if not c.get("seeds"):
        return "no runs yet"
    v = c.get("ci_verdict", "-")
    return v if v in ("agree", "disagree", "straddles") else str(c.get("by_numbers", c.get("verdict")))


def _verdict(c: dict[str, Any]) -> str:
    v = table_verdict(c)
    if v == "no runs yet":
        return v
    return f"**{v}**" + ("" if c.get("ci_verdict") in ("agree", "disagree", "straddles") else " (1 seed: no interval)")


def _baseline_cell(c: dict[str, Any]) -> str:
    b = c.get("baseline")
    if not b:
        return "-"
    change = b.get("change")
    shown = f"change {change:+.2f}" if change is not None and math.isfinite(change) else "no new number yet"
    seeds = b.get("seeds")  # the two campaigns' seed counts may differ: the change compares such means
    seeds = f"{seeds} seed{'s' * (seeds != 1)}; " if seeds else ""
    return f"{fmt(b['value'], b['lo'], b['hi'])} {b.get('ci_verdict') or '-'} ({seeds}{shown})"


def _trend_cell(c: dict[str, Any]) -> str:
    t = c.get("trend")
    if not t:
        return "-"
    pts = "; ".join(f"{frames_text(p['frames_per_run'])}: {fmt(p['value'], p['lo'], p['hi'])}" for p in t["points"])
    ch = t["change"]
    return f"{pts}; change {fmt(ch[0], ch[1], ch[2])}: {t['move']}"


def common_note(claims: list[dict[str, Any]]) -> str | None:
    """The budget note every measured row shares, if one does."""
    notes = {c.get("budget_note") for c in claims if c.get("seeds")}
    return notes.pop() if len(notes) == 1 else None


def claims_table(doc: dict[str, Any]) -> list[str]:
    claims, base = doc["claims"], doc.get("baseline")
    shared = common_note(claims)
    lines = ["## The paper's claims", "",
             "eama's number: mean over seeds with a 95% Student-t interval (differences: Welch, Welch-Satterthwaite df); "
             "stage-1 reward = last 10% of the stage-1 epochs, stage1_peak = highest mean over any 10% of consecutive "
             "stage-1 epochs (per ant and episode, from spawn to elimination: the public code logs another sum, "
             "about 0 for any unchanging policy, so the paper's stage-1 levels are not eama's; docs/environment.md, "
             "row 28), win rate = last 10% of the stage-2 epochs (training episodes; each epoch logs the rate "
             f"over the last {RECENT} episodes of the stage, so the mean reaches back that many episodes before them). "
             "The verdict judges the "
             "whole 95% interval: agree / disagree when all of it does, straddles when it crosses the claim's boundary "
             "(one seed: the mean's, said). Verdict rules: docs/studies.md. " + CPU_WORDS, ""]
    if shared:
        lines += [f"**Every measured row: {shared}.** The verdicts compare numbers; they are not a replication "
                  "(report.json's `verdict` says 'not comparable' for them; `judge_any_budget=true` judges anyway).", ""]
    for scen in doc["summary"]["scenarios"]:
        if f"claims_{scen}" in doc["files"]:
            lines += [f"![the paper's claims, {scen}](claims_{scen}.png)", ""]
        if f"trend_{scen}" in doc["files"]:
            lines += [f"![the claims against frames, {scen}](trend_{scen}.png)", ""]
    cols = ["claim", "paper", "eama [95% CI]", "verdict (whole CI)", "seeds"]
    cols += [f"{base['label']} [95% CI], verdict"] if base else []
    cols += ["budget trend (frames per run: eama)"] if doc.get("trend") else []
    cols += ["deterministic eval win rate [Wilson 95%]", "study / condition (quantity)", "notes", "frames (its runs, summed)",
             "CPU-h (its runs)"]
    lines += ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for c in claims:
        cond = c["subject"] + (f" - {c['other']}" if c["other"] else "")
        notes = [x for x in (c.get("shown"), c.get("budget_note") if c.get("budget_note") != shared else None,
                             None if c.get("seeds") else c.get("note")) if x]
        cells = [f"{c['id']}: {c['text']} ({c['figure']}, {c['scenario']})", c["paper"], fmt(c["value"], c["lo"], c["hi"]),
                 _verdict(c), str(c["seeds"])]
        cells += [_baseline_cell(c)] if base else []
        cells += [_trend_cell(c)] if doc.get("trend") else []
        cells += [c.get("eval", ""), f"{c['study']}: {cond} ({c['metric']})", "; ".join(notes),
                  frames_text(c.get("frames")), c.get("cpu_text") or "-"]
        lines.append("| " + " | ".join(cells) + " |")
    if not claims:
        lines.append("| (no finished run of this report's studies has a claim in the paper yet) |" + " |" * (len(cols) - 1))
    return lines + public_table(claims)


def public_table(claims: list[dict[str, Any]]) -> list[str]:
    """The stage-1 claims again in the public code's accounting, for the runs that logged it."""
    rows = [c for c in claims if c.get("public")]
    if not rows:
        return []
    lines = ["", "Stage-1 claims in the public code's accounting (the sum the authors' logs show, from the end of the "
             "previous episode to this one's: docs/environment.md, row 28), where every run of the claim logged it "
             "(`collection/ants/probe/stage1_episode_reward_public`); the same windows and verdict rules:", "",
             "| claim | paper | public accounting [95% CI] | verdict (whole CI) | seeds | eama's accounting |",
             "|---|---|---|---|---|---|"]
    for c in rows:
        p = c["public"]
        lines.append(f"| {c['id']}: {c['text']} | {c['paper']} | {fmt(p['value'], p['lo'], p['hi'])} | {_verdict(p)} | "
                     f"{p['seeds']} | {fmt(c['value'], c['lo'], c['hi'])} |")
    return lines


def conditions_table(doc: dict[str, Any]) -> list[str]:
    lines = ["", "## Final numbers per condition", "",
             "Training-time numbers: mean [95% t-interval] over seeds. Deterministic evaluation: the runs' last "
             "evaluation (`eval/`, policy means), wins pooled over seeds, Wilson 95% interval. " + CPU_WORDS, "",
             "| scenario | study | condition | matchup | seeds | stage-1 reward | training win rate "
             "| deterministic eval win rate | frames (all seeds) | CPU-h (all seeds) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in doc["conditions"]:
        lines.append(f"| {r['scenario']} | {r['study']} | {r['condition']} | {r['matchup']} | {len(r['seeds'])} | "
                     f"{fmt(*r['stage1_reward'][:3])} | {fmt(*r['train_win_rate'][:3])} | {r['eval_text']} | "
                     f"{frames_text(r['frames'])} | {r['cpu_text']} |")
    return lines


def formation_table(doc: dict[str, Any]) -> list[str]:
    from eama.evaluation.formation import DESCRIPTIONS, METRICS

    lines = ["", "## Formation metrics (deterministic evaluation episodes; docs/formation.md)", "",
             "Per-episode means of the runs' last evaluation, then mean [95% t-interval] over seeds (3 decimals: "
             "rare events such as joint pushes are fractions of a step in a hundred). "
             + "; ".join(f"{k}: {v}" for k, v in DESCRIPTIONS.items()) + ".", "",
             "| scenario | study | condition | " + " | ".join(METRICS) + " | joint pushes / episode |",
             "|---|---|---|" + "---|" * (len(METRICS) + 1)]
    for row in doc["conditions"]:
        f = row["formation"]
        lines.append(f"| {row['scenario']} | {row['study']} | {row['condition']} | "
                     + " | ".join(fmt(*f[m][:3], digits=3) for m in (*METRICS, "joint_pushes")) + " |")
    return lines


def progress(u: dict[str, Any]) -> str:
    """How far an unfinished run got, as its metrics say (epochs logged; its checkpoint may be a little behind)."""
    if u["state"] == "finished":  # it finished while the report was being made
        return "finished while this report was made (report again to include it)"
    return f"logged to epoch {u['epoch']} of {u['epochs'] or '?'} ({u['state']})"


def left_out(doc: dict[str, Any]) -> list[str]:
    lines = []
    if doc.get("empty"):
        lines += ["", "## Studies with no finished run yet (left out)", ""]
        lines += [f"- {Path(f).parent.name}/{Path(f).name}" for f in doc["empty"]]
    if doc["unfinished"]:
        lines += ["", "## Unfinished runs (left out)", ""]
        lines += [f"- {'; '.join(u['roles'])}: {u['run']}, " + progress(u) for u in doc["unfinished"]]
    return lines


def render(doc: dict[str, Any]) -> str:
    """report.md of a report's numbers."""
    lines = header(doc) + claims_table(doc)
    if doc["conditions"]:
        lines += conditions_table(doc) + formation_table(doc)
    return "\n".join(lines + left_out(doc)) + "\n"


__all__ = ["CPU_WORDS", "claims_table", "common_note", "conditions_table", "amount", "cpu_total", "dirty", "fmt", "formation_table",
           "frames_text", "header", "left_out", "progress", "render", "table_verdict"]
