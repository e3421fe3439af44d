"""The paper's study figures and a claims table from study runs, for `python -m eama.report` (eama/report.py).

What it writes: eama/report.py (the command).

The stage-1 quantity is the stage-1 reward per agent and episode measured for every team
(eama/evaluation/probes.py), so curriculum and non-curriculum ants are on one scale, as in the paper's figures;
the stage-1 window of a non-curriculum run is its first stage1_fraction of epochs (the paper's first
1000 of 2000). Verdict rules: eama/analysis/claims.py and docs/studies.md.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from eama.analysis.claims import CLAIMS, FIGURES, accepted, budget_note, judge, judge_interval, paper_text
from eama.analysis.data import RATE_DIFF_RANGE, RATE_RANGE, NoRunsYet, RunData, Study, aggregate, diff_ci, load_study, mean_ci
from eama.utils.cli import json_safe

STUDY_ORDER = ("curriculum_ablation", "curriculum_robustness", "arch_ablation", "arch_robustness")


def plot_panels(studies: list[Study], which: str, path: Path, smooth_window: int | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenario = studies[0].scenario
    # wide enough for the title even with one panel
    fig, axes = plt.subplots(1, len(studies), figsize=(max(4.0 * len(studies), 6.5), 3.2), squeeze=False)
    for ax, st in zip(axes[0], studies):
        for k, c in enumerate(st.conditions):
            if not c.runs:
                continue
            n_points = max(len(getattr(r, which)[0]) for r in c.runs)
            w = smooth_window if smooth_window is not None else max(1, n_points // 50)
            x, mean, lo, hi = aggregate(c.runs, which, w, RATE_RANGE if which == "stage2" else None)
            color = f"C{k}"
            ax.plot(x, mean, color=color, lw=1.3, label=f"{c.label} ({c.matchup}, n={len(c.runs)})")
            if not np.isnan(lo).all():
                ax.fill_between(x, lo, hi, color=color, alpha=0.2, lw=0)
        ax.set_title(f"{st.title}\nvs {st.opponent}" if st.opponent else st.title, fontsize=8)
        ax.set_xlabel("stage-1 epoch" if which == "stage1" else "stage-2 epoch", fontsize=8)
        ax.set_ylabel("ants stage-1 reward per episode" if which == "stage1" else "ants win rate (last 200 episodes)",
                      fontsize=8)
        if which == "stage2":
            ax.set_ylim(-0.02, 1.02)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6)
    fig_names = FIGURES.get(scenario, ("", ""))
    name = fig_names[0] if which == "stage1" else fig_names[1]
    fig.suptitle(f"{scenario}: {'stage-1 reward' if which == 'stage1' else 'stage-2 win rate'}"
                 f"{f' ({name} layout)' if name else ''}; mean over seeds, 95% t-interval", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


# ------------------------------------------------------------------ claims
SHORT_METRIC = {"stage2_win_rate": "", "stage1_reward": " (final)", "stage1_rise": " (rise)", "stage1_peak": " (peak)"}


def plot_claims(rows: list[dict[str, Any]], scenario: str, path: Path) -> Path | None:
    """The claims of one scenario as a picture: per claim the values the paper's number accepts (shaded),
    eama's mean with its 95% interval (bar; green: agrees by the numbers, red: not) and each seed (dots).
    Win-rate claims left, stage-1 reward claims right. None when the scenario has no measured claim."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_id = {c.id: c for c in CLAIMS}
    rows = [r for r in rows if r["scenario"] == scenario and r["id"] in by_id]
    groups = [[r for r in rows if r["metric"] == "stage2_win_rate"], [r for r in rows if r["metric"] != "stage2_win_rate"]]
    groups = [g for g in groups if g]
    if not groups or not any(r["seeds"] for r in rows):
        return None
    height = 0.9 + 0.32 * max(len(g) for g in groups)
    fig, axes = plt.subplots(1, len(groups), figsize=(7.5 * len(groups), height), squeeze=False, layout="constrained")
    for ax, g in zip(axes[0], groups):
        vals = [v for r in g for v in [r["value"], r["lo"], r["hi"], *r.get("values", [])] if not math.isnan(v)]
        marks = [x for r in g for x in accepted(by_id[r["id"]])[:2] if math.isfinite(x)]
        lo_x, hi_x = min(vals + marks), max(vals + marks)
        pad = 0.06 * (hi_x - lo_x or 1.0)
        lo_x, hi_x = lo_x - pad, hi_x + pad
        for y, r in enumerate(reversed(g)):
            a, b, _ = accepted(by_id[r["id"]])
            ax.fill_betweenx([y - 0.35, y + 0.35], max(a, lo_x), min(b, hi_x), color="0.85", lw=0)
            if r["seeds"]:
                color = "tab:green" if r.get("by_numbers") == "agree" else "tab:red"
                if not math.isnan(r["lo"]):
                    ax.plot([r["lo"], r["hi"]], [y, y], color=color, lw=2, solid_capstyle="butt")
                ax.plot([r["value"]], [y], "D", color=color, ms=5)
                if not r["other"]:
                    ax.plot(r.get("values", []), [y] * len(r.get("values", [])), "o", mfc="none", mec="k", ms=4)
            else:
                ax.text(lo_x + pad, y, "no runs yet", va="center", fontsize=6, color="0.4")
        labels = [f"{r['id']} {r['study'].replace('_', ' ').replace('curriculum', 'cur.').replace('robustness', 'robust.')}: "
                  f"{r['subject']}" + (f" - {r['other']}" if r["other"] else "") + SHORT_METRIC[r["metric"]]
                  for r in reversed(g)]
        ax.set_yticks(range(len(g)), labels, fontsize=6)
        ax.set_ylim(-0.6, len(g) - 0.4)
        ax.set_xlim(lo_x, hi_x)
        ax.tick_params(axis="x", labelsize=7)
        ax.set_xlabel("ants training win rate (differences: between conditions)" if g[0]["metric"] == "stage2_win_rate"
                      else "ants stage-1 reward per episode (final / rise / peak, per claim)", fontsize=7)
        ax.grid(axis="x", lw=0.3)
    fig.suptitle(f"{scenario}: the paper's claims (grey: values its number accepts) and eama's mean, 95% interval "
                 "(green: agrees by the numbers, red: not) and seeds (circles)", fontsize=8)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def _run_value(r: RunData, metric: str) -> float:
    if metric == "stage1_reward":
        return r.final("stage1")
    if metric == "stage1_rise":
        return r.final("stage1") - r.first("stage1")
    if metric == "stage1_peak":
        return r.peak("stage1")
    if metric == "stage2_win_rate":
        return r.final("stage2")
    raise ValueError(f"unknown claim metric {metric!r}")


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
        cpu = [r.cpu_hours for r in runs]
        if c.metric == "stage2_win_rate":  # the deterministic evaluation beside the training-time rate
            row["eval"] = _eval_text(subj.runs) + (f" vs {_eval_text(oth.runs)}" if oth is not None else "")
        row["values"] = a  # per seed, for the claims figure (a difference's seeds are not paired: its mean only)
        row.update(value=m, lo=lo, hi=hi, seeds=n, verdict=verdict,
                   note=(f"{note}; by the numbers: {by_numbers}" if note else ""),
                   frames=sum(r.frames for r in runs), cpu_hours=None if None in cpu else sum(cpu),
                   runs=[r.name for r in runs])
        rows.append(row)
    return rows


def _eval_text(runs: list[RunData]) -> str:
    """Wins of the runs' last deterministic evaluation pooled over seeds: 'rate [Wilson 95%] (k/n)'."""
    from eama.utils.stats import wilson_interval

    ev = [r for r in runs if r.eval_episodes]
    k, n = sum(r.eval_wins for r in ev), sum(r.eval_episodes for r in ev)
    if not n:
        return "-"
    lo, hi = wilson_interval(k, n)
    return f"{k / n:.2f} [{lo:.2f}, {hi:.2f}] ({k}/{n})"


# ------------------------------------------------------------------ markdown
def _fmt(m, lo=None, hi=None, digits=2) -> str:
    if m is None or (isinstance(m, float) and math.isnan(m)):
        return "-"
    s = f"{m:.{digits}f}"
    if lo is not None and not math.isnan(lo):
        s += f" [{lo:.{digits}f}, {hi:.{digits}f}]"
    return s


def _frames(n) -> str:
    return "-" if not n else (f"{n / 1e6:.1f} M" if n >= 1e5 else f"{n:,}")


def _cpu(h) -> str:
    return "?" if h is None else (f"{h:.2f}" if h >= 0.01 else f"{h * 3600:.0f} CPU-s")


def _cpu_total(h: float) -> str:
    s = _cpu(h)
    return s if s.endswith("CPU-s") else f"{s} CPU-hours"


def write_report(studies: list[Study], out: Path, judge_any_budget: bool = False,
                 smooth_window: int | None = None, empty: list[str] = (),
                 in_flight: list[dict[str, Any]] = ()) -> dict[str, Any]:
    """report.md/report.json and the figures into `out`; `empty`: study folders left out for having no finished
    run yet; `in_flight`: their started runs (entries of `unfinished_runs`), listed with the other unfinished ones."""
    from eama.evaluation.formation import DESCRIPTIONS, METRICS, RANGES

    out.mkdir(parents=True, exist_ok=True)
    scenarios = sorted({s.scenario for s in studies})
    order = {n: i for i, n in enumerate(STUDY_ORDER)}
    files: dict[str, str] = {}
    for scen in scenarios:
        sts = sorted((s for s in studies if s.scenario == scen), key=lambda s: (order.get(s.name, 99), s.name))
        files[f"stage1_{scen}"] = str(plot_panels(sts, "stage1", out / f"stage1_reward_{scen}.png", smooth_window))
        files[f"stage2_{scen}"] = str(plot_panels(sts, "stage2", out / f"stage2_win_rate_{scen}.png", smooth_window))
    claims = evaluate_claims(studies, judge_any_budget)
    from eama.analysis.attribution_claims import claim_rows  # Sections 5.4-5.5, from <root>/attribution/ outputs

    for scen in scenarios:
        made = plot_claims(claims, scen, out / f"claims_{scen}.png")
        if made:
            files[f"claims_{scen}"] = str(made)
    claims += claim_rows(sorted({s.folder.parent.parent for s in studies}, key=str), judge_any_budget)
    all_runs = {r.path.resolve(): r for s in studies for c in s.conditions for r in c.runs}
    commits: dict[str, tuple[bool, list[str]]] = {}  # commit -> (any run dirty, what made them so)
    for r in sorted(all_runs.values(), key=lambda r: str(r.path)):
        c = r.code.get("commit") or "unknown"
        dirty, changes = commits.get(c, (False, []))
        commits[c] = (dirty or bool(r.code.get("dirty")),
                      changes + [x for x in r.code.get("changes") or () if x not in changes])
    unknown = sum(r.cpu_hours is None for r in all_runs.values())  # no cores recorded (provenance.json)
    measured = [r for r in all_runs.values() if r.cpu_measured]
    estimated = [r for r in all_runs.values() if not r.cpu_measured and r.cpu_hours is not None]
    parts = []
    if measured:
        parts.append(f"{_cpu_total(sum(r.cpu_hours for r in measured))} measured (process CPU time logged per epoch, "
                     f"{len(measured)} runs)")
    if estimated:  # two measures, kept apart: the estimate is an upper bound
        parts.append(f"{_cpu_total(sum(r.cpu_hours for r in estimated))} estimated (training wall time x cores available "
                     f"to the job, {len(estimated)} runs from before the measurement: an upper bound, a job may use "
                     "fewer cores than it has)")
    how = " + ".join(parts) or "none counted"
    uncounted = f"; {unknown} run(s) of unknown cores not counted" if unknown else ""
    L = ["# eama study report", "",
         f"Studies: {', '.join(f'{s.name}/{s.scenario}' for s in studies)}; experiment size(s): "
         f"{', '.join(sorted({s.experiment for s in studies}))}; {len(all_runs)} finished runs, "
         f"{_frames(sum(r.frames for r in all_runs.values()))} frames, "
         f"{_cpu_total(sum(r.cpu_hours or 0 for r in all_runs.values()))}: "
         f"{how}{uncounted}.",
         "Code: " + ", ".join(f"{c[:10] if c != 'unknown' else c}{_dirty(d, tuple(ch))}"
                              for c, (d, ch) in sorted(commits.items())) + ".",
         ""]
    for scen in scenarios:
        L += [f"![stage-1 reward {scen}]({Path(files[f'stage1_{scen}']).name})", "",
              f"![stage-2 win rate {scen}]({Path(files[f'stage2_{scen}']).name})", ""]
    L += ["## The paper's claims", "",
          "eama's number: mean over seeds with a 95% Student-t interval (differences: Welch, "
          "Welch-Satterthwaite df); stage-1 reward = last 10% of the stage-1 epochs, stage1_peak = highest mean "
          "over any 10% of consecutive stage-1 epochs, win rate = last 10% of the stage-2 epochs "
          "(training episodes). The verdict judges the mean; 'over the CI' judges the whole interval by the numbers "
          "(agree / disagree / straddles the claim's boundary; '-' for one seed). Verdict rules: docs/studies.md. "
          "Runs at a budget other than the paper's are 'not comparable' (the note gives the verdict by the numbers).", ""]
    for scen in scenarios:
        if f"claims_{scen}" in files:
            L += [f"![the paper's claims, {scen}](claims_{scen}.png)", ""]
    L += ["| claim | figure | scenario | study | condition | paper | eama [95% CI] | seeds | verdict | over the CI | note | "
          "deterministic eval win rate [Wilson 95%] | frames | CPU-h |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in claims:
        cond = c["subject"] + (f" - {c['other']}" if c["other"] else "")
        cpu = _cpu(c.get("cpu_hours")) if c.get("frames") else "-"  # no runs behind it: nothing was spent
        L.append(f"| {c['id']}: {c['text']} | {c['figure']} | {c['scenario']} | {c['study']} | {cond} ({c['metric']}) | "
                 f"{c['paper']} | {_fmt(c['value'], c['lo'], c['hi'])} | {c['seeds']} | **{c['verdict']}** | "
                 f"{c.get('ci_verdict', '-')} | {c.get('note', '')} | {c.get('eval', '')} | {_frames(c.get('frames'))} | {cpu} |")
    if not claims:
        L.append("| (no study of this report has a claim in the paper) ||||||||||||")
    L += ["", "## Final numbers per condition", "",
          "Training-time numbers: mean [95% t-interval] over seeds. Deterministic evaluation: the runs' last "
          "evaluation (`eval/`, policy means), wins pooled over seeds, Wilson 95% interval.", "",
          "| scenario | study | condition | matchup | seeds | stage-1 reward | training win rate "
          "| deterministic eval win rate | frames | CPU-h |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    table = []
    for s in studies:
        for c in s.conditions:
            s1 = mean_ci([r.final("stage1") for r in c.runs])
            s2 = mean_ci([r.final("stage2") for r in c.runs], RATE_RANGE)
            ev = [r for r in c.runs if r.eval_episodes]
            k, n = sum(r.eval_wins for r in ev), sum(r.eval_episodes for r in ev)
            ev_s = _eval_text(c.runs)
            cpu = [r.cpu_hours for r in c.runs]
            L.append(f"| {s.scenario} | {s.name} | {c.label} | {c.matchup} | {len(c.runs)} | {_fmt(*s1[:3])} | "
                     f"{_fmt(*s2[:3])} | {ev_s} | {_frames(sum(r.frames for r in c.runs))} | "
                     f"{_cpu(None if None in cpu else sum(cpu)) if cpu else '-'} |")
            table.append({"scenario": s.scenario, "study": s.name, "condition": c.label, "matchup": c.matchup,
                          "seeds": [r.seed for r in c.runs], "stage1_reward": s1, "train_win_rate": s2,
                          "eval_wins": k, "eval_episodes": n,
                          "formation": {m: mean_ci([r.formation.get(m, float("nan")) for r in c.runs], RANGES[m])
                                        for m in (*METRICS, "joint_pushes")}})
    L += ["", "## Formation metrics (deterministic evaluation episodes; docs/formation.md)", "",
          "Per-episode means of the runs' last evaluation, then mean [95% t-interval] over seeds (3 decimals: "
          "rare events such as joint pushes are fractions of a step in a hundred). "
          + "; ".join(f"{k}: {v}" for k, v in DESCRIPTIONS.items()) + ".", "",
          "| scenario | study | condition | " + " | ".join(METRICS) + " | joint pushes / episode |",
          "|---|---|---|" + "---|" * (len(METRICS) + 1)]
    for row in table:
        f = row["formation"]
        L.append(f"| {row['scenario']} | {row['study']} | {row['condition']} | "
                 + " | ".join(_fmt(*f[m][:3], digits=3) for m in (*METRICS, "joint_pushes")) + " |")
    if empty:
        L += ["", "## Studies with no finished run yet (left out)", ""] + [
            f"- {Path(f).parent.name}/{Path(f).name}" for f in empty]
    unfinished = merge_shared(unfinished_runs(studies) + list(in_flight))
    if unfinished:
        L += ["", "## Unfinished runs (left out)", ""]
        L += [f"- {'; '.join(u['roles'])}: {u['run']}, " + _progress(u) for u in unfinished]
    (out / "report.md").write_text("\n".join(L) + "\n")
    files["report"] = str(out / "report.md")
    doc = {"studies": [{"name": s.name, "scenario": s.scenario, "folder": _shown(s.folder)} for s in studies],
           "claims": claims, "conditions": table, "unfinished": unfinished, "files": files}
    # strict JSON: an undefined number (an interval over one seed, a claim with no runs) is null
    (out / "report.json").write_text(json.dumps(json_safe(doc), indent=1, default=str, allow_nan=False))
    files["json"] = str(out / "report.json")
    return doc


def _dirty(dirty: bool | None, changes: tuple[str, ...]) -> str:
    """' (dirty: <what git status said>)' for a run started from a tree that was not its commit."""
    if not dirty:
        return ""
    return f" (dirty: {'; '.join(changes[:3])}{'; ...' if len(changes) > 3 else ''})" if changes else " (dirty)"


def _shown(p: Path) -> str:
    """`p` relative to the working directory when under it: the report is committed, its machine's paths are not."""
    try:
        return str(Path(p).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def _progress(u: dict[str, Any]) -> str:
    """How far an unfinished run got, as its metrics say (epochs logged; its checkpoint may be a little behind)."""
    if u["state"] == "finished":  # it finished while the report was being made
        return "finished while this report was made (report again to include it)"
    return f"logged to epoch {u['epoch']} of {u['epochs'] or '?'} ({u['state']})"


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


def report(paths: list[str | Path], out: str | Path | None = None, judge_any_budget: bool = False,
           smooth_window: int | None = None) -> dict[str, Any]:
    from eama.studies.sweep import find_study_folders

    folders = find_study_folders(paths)
    studies, empty = [], []
    for f in folders:
        try:
            studies.append(load_study(f))
        except NoRunsYet as err:
            if len(folders) == 1:
                raise
            empty.append((f, err))
    if not studies:  # every folder is empty: say so for the first
        raise empty[0][1]
    for f, err in empty:  # a campaign in progress: its later studies have no finished run yet
        print(f"eama.report: {f} has no finished run yet ({len(err.in_flight)} started); left out", file=sys.stderr)
    in_flight = [_unfinished_entry(*entry) for _, err in empty for entry in err.in_flight]
    out = Path(out) if out else Path("reports") / Path(paths[0]).resolve().name
    return write_report(studies, out, judge_any_budget, smooth_window, empty=[str(f) for f, _ in empty],
                        in_flight=in_flight)
