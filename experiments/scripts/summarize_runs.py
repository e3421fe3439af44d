"""Initial vs final numbers of run folders, per stage (the tables in docs/training.md).

    python experiments/scripts/summarize_runs.py runs/laptop-* [--window 20]

For each run and each phase: the mean of a metric over the phase's first and last `window` epochs
(per-step reward, per-episode reward of each team, the stage's reward term, ants win rate,
episode length), and the deterministic evaluation after the phase.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from eama.storage.metrics_log import metric_phases, metrics_path, read_metrics  # noqa: E402

METRICS = ["collection/ants/reward", "collection/bugs/reward", "collection/ants/episode_reward",
           "collection/bugs/episode_reward", "collection/ants_win_rate", "collection/bugs_win_rate",
           "collection/episode_length"]
EVAL = ["eval/ants_win_rate", "eval/bugs_win_rate", "eval/draw_rate", "eval/length", "eval/episodes"]


def phase_table(run: Path, window: int) -> dict:
    out = {}
    for phase in metric_phases(run):
        m = read_metrics(run, phase)
        entry = {}
        for name in METRICS:
            if name in m:
                ys = [v for _, v in sorted(m[name])]
                w = min(window, max(1, len(ys) // 2))
                entry[name] = {"first": sum(ys[:w]) / w, "last": sum(ys[-w:]) / w, "epochs": len(ys)}
        entry["eval"] = {k: m[k][-1][1] for k in EVAL if k in m}
        out[phase] = entry
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--window", type=int, default=20, help="epochs averaged at each end of a phase")
    ap.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = ap.parse_args(argv)
    everything = {}
    for run in args.runs:
        if not metrics_path(run).is_file():
            print(f"skip {run}: no metrics.csv(.gz)", file=sys.stderr)
            continue
        cfg = json.loads((run / "config.json").read_text())
        table = phase_table(run, args.window)
        everything[str(run)] = table
        print(f"\n{run.name}  (seed {cfg['seed']}, {cfg['collector']['num_envs']} envs x {cfg['algo']['horizon']})")
        for phase, entry in table.items():
            print(f"  {phase}:")
            for name in METRICS:
                if name in entry:
                    e = entry[name]
                    print(f"    {name:34s} first {e['first']:9.4f}  last {e['last']:9.4f}  ({e['epochs']} epochs)")
            if entry["eval"]:
                print("    eval: " + ", ".join(f"{k.split('/')[-1]}={v:.3f}" for k, v in entry["eval"].items()))
    if args.json:
        args.json.write_text(json.dumps(everything, indent=1))


if __name__ == "__main__":
    main()
