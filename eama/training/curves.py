"""curves.png of a run folder: per-team reward, ants win rate, episode length and PPO KL over epochs."""
from __future__ import annotations

import os
from pathlib import Path

from eama.envs.settings import TEAMS
from eama.storage.metrics_log import read_metrics

PANELS = [("collection/{team}/reward", "reward per live agent-step"),
          ("collection/ants_win_rate", "ants win rate (last 200 episodes of the stage)"),
          ("collection/episode_length", "episode length"),
          ("train/{team}/kl", "KL (live agent-steps; drives the lr)")]


def plot_curves(run_dir: str | os.PathLike, out: str | os.PathLike | None = None) -> str | None:
    """Draw PANELS from <run_dir>/metrics.csv to `out` (default <run_dir>/curves.png); None without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    m = read_metrics(run_dir)
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4.2 * len(PANELS), 3.2))
    for ax, (key, title) in zip(axes, PANELS):
        for team in (TEAMS if "{team}" in key else (None,)):
            name = key.format(team=team) if team else key
            if name in m:
                xs, ys = zip(*m[name])
                ax.plot(xs, ys, label=team or name.split("/")[-1])
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("epoch")
        if ax.lines:
            ax.legend(fontsize=7)
        else:  # a metric this run does not log (a learner without PPO's KL): say so, not an empty axis
            ax.text(0.5, 0.5, "not logged by this run", ha="center", va="center", transform=ax.transAxes, fontsize=8)
    fig.tight_layout()
    path = Path(out) if out else Path(run_dir) / "curves.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


__all__ = ["PANELS", "plot_curves"]
