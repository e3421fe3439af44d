"""Plot training curves of one or more run folders (their metrics.csv), mean +- std over runs per group.

    python experiments/scripts/plot_curves.py runs/laptop-* --out curves.png
    python experiments/scripts/plot_curves.py runs/paper-* --group teams.ants.arch \
        --metrics collection/ants/episode_reward collection/ants_win_rate

Runs are grouped by a config value (dotted path into the run's config.json; default: one curve per
run); curves are smoothed with a moving average (--smooth epochs) and stage boundaries are marked.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from eama.storage.metrics_log import metrics_path, read_metrics  # noqa: E402

DEFAULT_METRICS = ["collection/ants/episode_reward", "collection/bugs/episode_reward", "collection/ants_win_rate",
                   "collection/episode_length"]


def _config_value(run: Path, dotted: str):
    """The run's config.json value at `dotted`; "default" where the run's config does not set it (its env
    section holds the overrides only: a run on the default arena has no env.ant.max_torque)."""
    from eama.schema.compat import upgrade_config_dict  # config.json of older versions in today's keys (teams.<t>.reward)

    cfg = upgrade_config_dict(json.loads((run / "config.json").read_text()), stored=True)
    for part in dotted.split("."):
        if not isinstance(cfg, dict) or part not in cfg:
            return "default"
        cfg = cfg[part]
    return cfg


def _series(metrics: dict, name: str, smooth: int) -> tuple[np.ndarray, np.ndarray] | None:
    if name not in metrics:
        return None
    xs, ys = map(np.asarray, zip(*metrics[name]))
    if smooth > 1 and len(ys) >= smooth:
        kernel = np.ones(smooth) / smooth
        ys = np.convolve(ys, kernel, mode="valid")
        xs = xs[smooth - 1:]
    return xs, ys


def _stage_boundaries(runs: list[Path]) -> list[int]:
    """The epochs at which the runs' curricula change stage (one per distinct budget)."""
    out = set()
    for r in runs:
        cfg = json.loads((r / "config.json").read_text())
        if cfg["curriculum"]["name"] == "two_stage":
            out.add(max(1, round(cfg["train"]["epochs"] * cfg["curriculum"]["stage1_fraction"])))
    return sorted(out)


def main(argv: list[str] | None = None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path, help="run folders holding metrics.csv (or an export's metrics.csv.gz)")
    ap.add_argument("--metrics", nargs="+", default=DEFAULT_METRICS, help="metric names to plot")
    ap.add_argument("--group", nargs="+", default=None,
                    help="config key(s) to group runs by (e.g. teams.ants.arch teams.ants.curriculum)")
    ap.add_argument("--smooth", type=int, default=10, help="moving-average window in epochs")
    ap.add_argument("--out", type=Path, default=Path("curves.png"), help="output image")
    args = ap.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [r for r in args.runs if metrics_path(r).is_file()]
    if not runs:
        raise SystemExit(f"plot_curves: none of {[str(r) for r in args.runs]} holds a metrics.csv(.gz)")
    groups: dict[str, list[Path]] = {}
    for r in runs:
        key = " ".join(f"{g.split('.')[-1]}={_config_value(r, g)}" for g in args.group) if args.group else r.name
        groups.setdefault(key, []).append(r)
    fig, axes = plt.subplots(1, len(args.metrics), figsize=(4.3 * len(args.metrics), 3.3), squeeze=False)
    for ax, name in zip(axes[0], args.metrics):
        for k, (label, members) in enumerate(groups.items()):  # a group keeps its colour in every panel
            curves = [s for s in (_series(read_metrics(r), name, args.smooth) for r in members) if s is not None]
            if not curves:
                continue
            n = min(len(c[0]) for c in curves)
            xs = curves[0][0][:n]
            ys = np.stack([c[1][:n] for c in curves])
            mean = ys.mean(0)
            ax.plot(xs, mean, color=f"C{k % 10}", label=f"{label} (n={len(curves)})" if args.group else label)
            if len(curves) > 1:
                ax.fill_between(xs, mean - ys.std(0), mean + ys.std(0), color=f"C{k % 10}", alpha=0.2)
        for b in _stage_boundaries(runs):  # every budget's, where runs of several are drawn
            ax.axvline(b, color="grey", ls=":", lw=1)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("epoch")
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return fig


if __name__ == "__main__":
    main()
