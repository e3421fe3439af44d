"""Cross-play's outputs, for eama/analysis/crossplay.py: the win-rate matrix, Bradley-Terry ratings (table and
figure, eama/analysis/ratings.py), the robustness table (co-trained vs never-met opponents), crossplay.json
(the record of what was played, rewritten after each batch) and crossplay.csv."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from eama.utils.images import save_figure


def _matrix(records, ants, bugs, key="ants_win_rate"):
    M = np.full((len(ants), len(bugs)), np.nan)
    ai = {p.run_name: i for i, p in enumerate(ants)}
    bj = {p.run_name: j for j, p in enumerate(bugs)}
    for r in records:
        M[ai[r["ants_run"]], bj[r["bugs_run"]]] = r[key]
    return M


def plot_matrix(records, ants, bugs, path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    M = _matrix(records, ants, bugs)
    A, B = M.shape
    fig, ax = plt.subplots(figsize=(max(6.0, 3.5 + 0.55 * B), max(3.5, 2.6 + 0.4 * A)))
    im = ax.imshow(M, vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
    ax.set_xticks(range(B), [f"{p.config} bugs\n({p.run_name})" for p in bugs], rotation=60, ha="right", fontsize=6)
    ax.set_yticks(range(A), [f"{p.config} ants ({p.run_name})" for p in ants], fontsize=6)
    for i in range(A):
        for j in range(B):
            if ants[i].run == bugs[j].run:  # outlined at any size (the numbers below are left out past 400 cells)
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, edgecolor="black", lw=1.0))
            if A * B <= 400:
                ax.text(j, i, f"{M[i, j]:.2f}", ha="center", va="center", fontsize=5)
    ax.set_title(title + "\nants win rate (outlined: co-trained pair)", fontsize=8)
    fig.colorbar(im, ax=ax, fraction=0.04)
    fig.tight_layout()
    save_figure(fig, path, dpi=130, bbox_inches="tight")  # long run labels must not be cut off
    plt.close(fig)
    return path


def rate(records, ants, bugs, n_boot: int = 200, seed: int = 0):
    from eama.analysis.ratings import bootstrap_ratings

    W, D, N = (_matrix(records, ants, bugs, k) for k in ("wins", "draws", "episodes"))
    return bootstrap_ratings(np.nan_to_num(W), np.nan_to_num(D), np.nan_to_num(N), n_boot=n_boot, seed=seed,
                             ants_groups=[p.config for p in ants], bugs_groups=[p.config for p in bugs])


def ratings_table(r, ants, bugs) -> str:
    from eama.analysis.ratings import ELO_PER_LOGIT, elo

    rows = [(p, "ants", r.ants[i], None if r.ants_ci is None else r.ants_ci[i]) for i, p in enumerate(ants)]
    rows += [(p, "bugs", r.bugs[j], None if r.bugs_ci is None else r.bugs_ci[j]) for j, p in enumerate(bugs)]
    rows.sort(key=lambda x: (x[1], -x[2]))
    over = [f"{ci[0]:+.2f} to {ci[1]:+.2f} over {what}"
            for ci, what in ((r.side_ci, "episodes"), (r.side_policy_ci, "policies")) if ci]
    side = f"{r.side:+.2f}" + (f" ({'; '.join(over)})" if over else "")
    out = ["# Ratings (Bradley-Terry with a side term, eama/analysis/ratings.py)", "",
           "P(ants i beat bugs j) = sigmoid(a_i - b_j + h); draws count half; each team's ratings centred at 0.",
           f"Side term h (the ants' advantage) = {side} logits = {ELO_PER_LOGIT * r.side:+.0f} Elo points.",
           "Intervals: 95% bootstrap over each pairing's episodes (win/draw/loss counts resampled): the noise of "
           "these episodes for these policies, not the spread a new seed would add; h also over the policies "
           "(each team's runs resampled with replacement within their configuration): how far other runs of the "
           "same conditions could move it.", "",
           "| team | config | run | rating (logit) | 95% bootstrap | Elo |", "|---|---|---|---|---|---|"]
    for p, team, v, ci in rows:
        ci_s = f"{ci[0]:+.2f} to {ci[1]:+.2f}" if ci is not None else "-"
        out.append(f"| {team} | {p.config} | {p.run_name} | {v:+.2f} | {ci_s} | {float(elo(v)):.0f} |")
    return "\n".join(out) + "\n"


def plot_ratings(r, ants, bugs, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [(f"ants {p.config} ({p.run_name})", r.ants[i], None if r.ants_ci is None else r.ants_ci[i], "tab:red")
            for i, p in enumerate(ants)]
    rows += [(f"bugs {p.config} ({p.run_name})", r.bugs[j], None if r.bugs_ci is None else r.bugs_ci[j], "tab:blue")
             for j, p in enumerate(bugs)]
    rows.sort(key=lambda x: x[1])
    fig, ax = plt.subplots(figsize=(6.5, 0.8 + 0.22 * len(rows)))
    for k, (label, v, ci, color) in enumerate(rows):
        # a percentile interval need not contain the point estimate (few resamples, a skewed fit)
        err = None if ci is None else [[max(0.0, v - ci[0])], [max(0.0, ci[1] - v)]]
        ax.errorbar(v, k, xerr=err, fmt="o", color=color, ms=4, capsize=2)
    ax.set_yticks(range(len(rows)), [x[0] for x in rows], fontsize=6)
    ax.axvline(0, color="0.7", lw=0.8)
    ax.set_xlabel(f"rating (logit; each team centred at 0); side term h = {r.side:+.2f}", fontsize=8)
    ax.set_title("Bradley-Terry ratings, 95% bootstrap intervals (red: ants, blue: bugs)", fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=130, bbox_inches="tight")  # long run labels must not be cut off
    plt.close(fig)
    return path


def _rate_cells(w: int, n: int) -> tuple[str, str]:
    """('rate', 'lo-hi') of w wins in n episodes; a cell with no counted episode (every one cut short by a
    physics reset) says so."""
    from eama.utils.stats import wilson_interval

    if n == 0:
        return "-", "no episode counted"
    lo, hi = wilson_interval(w, n)
    return f"{w / n:.2f}", f"{lo:.2f}-{hi:.2f}"


def robustness(records) -> str:
    """Co-trained vs never-met opponents, pooled over seeds, by ants config x bugs config."""
    cells: dict[tuple[str, str, str], list[int]] = {}
    for r in records:
        kind = "co-trained" if r["co_trained"] else "never met"
        c = cells.setdefault((r["ants_config"], r["bugs_config"], kind), [0, 0])
        c[0] += r["wins"]
        c[1] += r["episodes"]
    lines = ["# Robustness: do ants beat bugs they never trained with?", "",
             "Ants win rate (a draw is not a win; the ratings count it half) pooled over the pairings of each kind "
             "(episodes in brackets), Wilson 95% interval over "
             "the pooled episodes (they are counted as independent: the spread between seeds is not in it, so the "
             "interval is narrower than one over runs). 'never met': the bugs of another run (another configuration "
             "or another seed); its ants are every run of that ants configuration, whichever bugs they trained "
             "against.", "",
             "| ants | bugs | opponents | ants win rate | 95% CI | episodes |", "|---|---|---|---|---|---|"]
    for (a, b, kind), (w, n) in sorted(cells.items()):
        shown, ci = _rate_cells(w, n)
        lines.append(f"| {a} | {b} | {kind} | {shown} | {ci} | {n} |")
    unseen: dict[str, list[int]] = {}
    for r in records:
        if not r["co_trained"]:
            c = unseen.setdefault(r["ants_config"], [0, 0])
            c[0] += r["wins"]
            c[1] += r["episodes"]
    if unseen:
        lines += ["", "Against every bug they never met (episodes pooled over every such bugs run):", ""]
        for a, (w, n) in sorted(unseen.items()):
            shown, ci = _rate_cells(w, n)
            lines.append(f"- {a} ants: {shown} ({ci}, {n} episodes)")
    return "\n".join(lines) + "\n"


def action_mode(deterministic: bool) -> str:
    return "deterministic (means)" if deterministic else "sampled actions"


def write_document(out: Path, scenario: str, deterministic: bool, settings: dict[str, Any] | None,
                   records: list[dict[str, Any]], complete: bool) -> Path:
    """<out>/crossplay.json, the one record of what was played (atomically: a kill keeps the last batch's)."""
    from eama.utils.atomic import write_atomic
    from eama.utils.cli import json_safe

    out.mkdir(parents=True, exist_ok=True)
    path = out / "crossplay.json"
    write_atomic(path, json.dumps(json_safe({"scenario": scenario, "actions": action_mode(deterministic),
                                             "settings": settings, "complete": complete, "pairings": records}),
                                  indent=1, allow_nan=False))  # strict JSON: an undefined mean is null
    return path


def write_outputs(records, ants, bugs, scenario: str, out: Path, deterministic: bool, n_boot: int = 200,
                  seed: int = 0, settings: dict[str, Any] | None = None) -> dict[str, Path]:
    import csv

    mode = action_mode(deterministic)
    paths = {"json": write_document(out, scenario, deterministic, settings, records, complete=True),
             "csv": out / "crossplay.csv"}
    with open(paths["csv"], "w", newline="") as f:
        keys = [k for k in records[0] if k != "ants_win_ci95"] + ["ci_lo", "ci_hi"]
        wr = csv.DictWriter(f, fieldnames=keys)
        wr.writeheader()
        for r in records:
            wr.writerow({**{k: v for k, v in r.items() if k != "ants_win_ci95"}, "ci_lo": r["ants_win_ci95"][0],
                         "ci_hi": r["ants_win_ci95"][1]})
    n = records[0]["episodes"]
    paths["matrix"] = plot_matrix(records, ants, bugs, out / "crossplay_matrix.png",
                                  f"{scenario} cross-play, {n} {mode} episodes per pairing")
    r = rate(records, ants, bugs, n_boot=n_boot, seed=seed)
    paths["ratings_md"] = out / "ratings.md"
    paths["ratings_md"].write_text(ratings_table(r, ants, bugs))
    paths["ratings_png"] = plot_ratings(r, ants, bugs, out / "ratings.png")
    paths["robustness"] = out / "robustness.md"
    paths["robustness"].write_text(robustness(records))
    return paths


__all__ = ["action_mode", "plot_matrix", "plot_ratings", "rate", "ratings_table", "robustness", "write_document",
           "write_outputs"]
