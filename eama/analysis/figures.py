"""The report's figures (eama/analysis/report.py): the paper's study panels, the claims against the paper's
numbers, and each claim's number against training frames (the budget trend)."""
from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from eama.analysis.claims import CLAIMS, FIGURES, PAPER_EPOCHS, PAPER_FRAMES_PER_EPOCH, accepted
from eama.analysis.data import RATE_RANGE, Study, aggregate
from eama.utils.images import save_figure


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _suptitle(fig, text: str, fontsize: float) -> None:
    """The figure's title, wrapped to its width (a figure of one or two panels is narrower than one line)."""
    chars = int(fig.get_figwidth() * 72 / (0.58 * fontsize))  # a DejaVu Sans character averages 0.5-0.55 em
    fig.suptitle(textwrap.fill(text, max(chars, 20)), fontsize=fontsize)


def plot_panels(studies: list[Study], which: str, path: Path, smooth_window: int | None = None) -> Path:
    plt = _pyplot()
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
        ax.set_ylabel("ants stage-1 reward per episode" if which == "stage1" else "ants win rate (last 200 episodes of the stage)",
                      fontsize=8)
        if which == "stage2":
            ax.set_ylim(-0.02, 1.02)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6)
    fig_names = FIGURES.get(scenario, ("", ""))
    name = fig_names[0] if which == "stage1" else fig_names[1]
    _suptitle(fig, f"{scenario}: {'stage-1 reward' if which == 'stage1' else 'stage-2 win rate'}"
              f"{f' ({name} layout)' if name else ''}; mean over seeds, 95% t-interval", 9)
    fig.tight_layout()
    save_figure(fig, path, dpi=130)
    plt.close(fig)
    return path


SHORT_METRIC = {"stage2_win_rate": "", "stage1_reward": " (final)", "stage1_rise": " (rise)", "stage1_peak": " (peak)"}


def plot_claims(rows: list[dict[str, Any]], scenario: str, path: Path) -> Path | None:
    """The claims of one scenario as a picture: per claim the values the paper's number accepts (shaded),
    eama's mean with its 95% interval (bar; green: agrees by the numbers, red: not) and each seed (dots).
    Win-rate claims left, stage-1 reward claims right. None when the scenario has no measured claim."""
    plt = _pyplot()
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
    _suptitle(fig, f"{scenario}: the paper's claims (grey: values its number accepts) and eama's mean, 95% interval "
              "(green: agrees by the numbers, red: not) and seeds (circles)", 8)
    save_figure(fig, path, dpi=130)
    plt.close(fig)
    return path


def _paper_point(claim) -> float:
    """Where the paper's number sits on a claim's axis: its value, or the middle of its range."""
    return claim.value if claim.value is not None else 0.5 * (claim.lo + claim.hi)


def _nan(x) -> float:
    return float("nan") if x is None else float(x)


def plot_trend(trends: list[dict[str, Any]], scenario: str, path: Path) -> Path | None:
    """Each claim of `scenario` measured at two or more budgets: its number (mean over seeds, 95% interval)
    against training frames per run (log scale), the values the paper's number accepts (grey band) and the
    paper's number at the paper's budget (a star, its accepted values as the bar); each panel's title says
    whether the number moves towards the paper's (eama/analysis/trend.py). None when no claim has two budgets."""
    plt = _pyplot()
    by_id = {c.id: c for c in CLAIMS}
    rows = [t for t in trends if t["scenario"] == scenario and t["id"] in by_id and len(t["points"]) >= 2]
    if not rows:
        return None
    cols = min(4, len(rows))
    n_rows = math.ceil(len(rows) / cols)
    fig, axes = plt.subplots(n_rows, cols, figsize=(3.4 * cols, 2.7 * n_rows), squeeze=False, layout="constrained")
    paper_frames = PAPER_FRAMES_PER_EPOCH * PAPER_EPOCHS
    for ax, t in zip(axes.flat, rows):
        c = by_id[t["id"]]
        a, b, _ = accepted(c)
        pts = t["points"]
        xs = [p["frames_per_run"] for p in pts]
        ys, los, his = (np.array([_nan(p[k]) for p in pts]) for k in ("value", "lo", "hi"))
        star = _paper_point(c)
        seen = [v for v in [*ys, *los, *his, star, a, b] if math.isfinite(v)]
        y0, y1 = min(seen), max(seen)
        pad = 0.08 * (y1 - y0 or 1.0)
        y0, y1 = y0 - pad, y1 + pad
        ax.axhspan(max(a, y0), min(b, y1), color="0.85", lw=0)
        err = np.nan_to_num(np.vstack([ys - los, his - ys]), nan=0.0)
        ax.errorbar(xs, ys, yerr=err, fmt="o-", color="tab:blue", ms=4, capsize=3, lw=1.2)
        bar = None if not (math.isfinite(a) and math.isfinite(b)) else [[star - a], [b - star]]
        ax.errorbar([paper_frames], [star], yerr=bar, fmt="*", color="k", ms=9, capsize=3)
        ax.set_xscale("log")
        ax.set_xlim(min(xs) / 1.8, paper_frames * 1.8)
        ax.set_ylim(y0, y1)
        ax.tick_params(labelsize=6)
        ax.set_xlabel("training frames per run (star: the paper's budget)", fontsize=6)
        who = c.subject + (f" - {c.other}" if c.other else "")
        ax.set_title(f"{c.id} {c.study.replace('_', ' ')}: {who}{SHORT_METRIC[c.metric]}\n{t['move']}", fontsize=7)
    for ax in list(axes.flat)[len(rows):]:
        ax.set_visible(False)
    _suptitle(fig, f"{scenario}: each claim's number against frames (mean over seeds, 95% interval), the values the "
              "paper's number accepts (grey) and the paper's number (star)", 8)
    save_figure(fig, path, dpi=130)
    plt.close(fig)
    return path
