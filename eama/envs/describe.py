"""Measure the Ant and the Bug in simulation (Figure 1 of the paper) and the team balance.

    python -m eama.describe [profile=authors|paper] [revision=N] [ant.max_torque=15 ...]
                            [out=outputs/agents.png] [episodes=8] [balance=false] [limits=false] [json=PATH]

Five metrics per agent type, each measured on a one-agent world built from the same config
the arena uses (`world.agent_spec`, so overrides of `AgentConfig` carry over):
- mass [kg]: subtree mass of the torso in the compiled model;
- footprint radius [m]: after settling in the standing pose, the largest planar distance from
  the torso centre to any point of the agent's geoms;
- total torque [N m]: what all joints can give at once: the sum of the actuators' force limits,
  or for an unbounded servo kp x the largest target-to-joint error its target range allows;
- peak joint speed [rad/s]: hips step from one limit to the other while standing; the mean over
  hips of the highest hip speed reached (agility);
- push resistance [N]: a horizontal force on the torso ramped slowly from 0; the force at which
  the standing agent has been displaced 0.15 m.
Also printed, not charted: top speed [m/s] of the scripted gait (eama.envs.gaits, best of a few
cycle frequencies, heading held by yaw feedback), and how far joints pass their limits in 3a2b
under uniform random actions (eama.envs.limits: degrees past the limit p50 / p99 / max per team).

Balance:
- static team push test: the force that moves a column of 1, 2, 3 standing ants 0.15 m, against
  the bug's push resistance;
- full arena episodes (`make_env`, shrinking ring, all rules) in 1a1b, 2a1b, 3a1b and 3a2b with
  every agent running the scripted `ChasePolicy` (walk at the nearest living opponent; also
  3a1b with the ants holding the centre): win counts;
- a ring-free push contest (a column of ants against one bug, everybody walking at the other
  team): how far the bug is pushed back in 6 s.

The measurements: eama/envs/measurements.py (one agent) and eama/envs/balance.py (teams); this
module draws the chart and prints the table; eama/describe.py is its command line.
"""
from __future__ import annotations

import dataclasses
import platform
import sys
from pathlib import Path

import mujoco
import numpy as np

from eama.envs.balance import ARENA_CONTESTS, arena_contest, group_push_resistance, push_contest
from eama.envs.config import EnvConfig
from eama.envs.measurements import METRICS, agent_metrics

TYPE_NAMES = {"ants": "Ant", "bugs": "Bug"}


# ---------------------------------------------------------------------------- chart
def plot_figure1(metrics: dict[str, dict], out: str | Path, profile: str | None = None,
                 overrides: dict | None = None) -> Path:
    """Figure 1: horizontal bars of the raw metrics (left), radar of the max-normalised ones (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    colors = {"ants": "#d95f02", "bugs": "#1b9e77"}
    fig = plt.figure(figsize=(10, 4.2), dpi=80)
    k = len(METRICS)
    for i, (key, label, unit) in enumerate(METRICS):
        ax = fig.add_subplot(k, 2, 2 * i + 1)
        vals = [metrics[t][key] for t in ("ants", "bugs")]
        ax.barh([0, 1], vals, color=[colors["ants"], colors["bugs"]], height=0.7)
        ax.set_yticks([0, 1], ["Ant", "Bug"], fontsize=8)
        ax.invert_yaxis()
        ax.set_title(f"{label} [{unit}]", fontsize=9, loc="left", pad=2)
        ax.set_xlim(0, max(vals) * 1.25)
        for y, v in enumerate(vals):
            ax.text(v, y, f" {v:.3g}", va="center", fontsize=8)
        ax.tick_params(axis="x", labelsize=7)
        for side in ("top", "right"):
            ax.spines[side].set_visible(False)
    ax = fig.add_subplot(1, 2, 2, projection="polar")
    angles = np.linspace(0, 2 * np.pi, k, endpoint=False)
    for team in ("ants", "bugs"):
        norm = [metrics[team][key] / max(metrics["ants"][key], metrics["bugs"][key]) for key, _, _ in METRICS]
        ax.plot(np.append(angles, angles[0]), norm + norm[:1], color=colors[team], lw=2, label=TYPE_NAMES[team])
        ax.fill(np.append(angles, angles[0]), norm + norm[:1], color=colors[team], alpha=0.25)
    ax.set_xticks(angles, [label for _, label, _ in METRICS], fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_yticks([0.25, 0.5, 0.75, 1.0], ["", "", "", "1"], fontsize=7)
    ax.legend(loc="upper right", bbox_to_anchor=(1.3, 1.12), fontsize=8)
    where = f", {profile} profile" if profile else ""
    where += "".join(f", {k.replace('__', '.')}={v}" for k, v in (overrides or {}).items())  # the chart says its arena
    title = f"Ant vs Bug, measured in simulation{where} (radar: each metric / the larger of the two)"
    fig.suptitle(title, fontsize=10 if len(title) < 100 else 8.5)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


# ---------------------------------------------------------------------------- CLI
def machine_info() -> str:
    import os

    return f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()}, mujoco {mujoco.__version__}"


def describe(out: str | Path = "outputs/agents.png", episodes: int = 16, balance: bool = True,
             cfg: EnvConfig | None = None, seed: int = 0, limits: bool = True, overrides: dict | None = None) -> dict:
    """`overrides`: the make_env overrides `cfg` was built with (the arena episodes and the limit
    measurement build their own worlds from them)."""
    from tqdm import tqdm

    cfg = cfg or EnvConfig()
    arena = {"profile": cfg.profile, "revision": cfg.revision, **(overrides or {})}
    metrics = {}
    for team in tqdm(("ants", "bugs"), desc="agent metrics", leave=False, file=sys.stderr):
        metrics[team] = agent_metrics(cfg.agent_config(team), cfg.physics)
    result = {"machine": machine_info(), "profile": cfg.profile, "revision": cfg.revision,
              "overrides": dict(overrides or {}), "metrics": metrics,
              "config": {t: dataclasses.asdict(cfg.agent_config(t)) for t in ("ants", "bugs")}}
    print(f"machine: {result['machine']}; arena profile: {cfg.profile}, revision {cfg.revision}"
          f"{', overrides ' + str(overrides) if overrides else ''}")
    print(f"{'metric':<22}{'Ant':>10}{'Bug':>10}{'Bug/Ant':>9}")
    rows = [(k, f"{label} [{unit}]") for k, label, unit in METRICS]
    rows += [("dof", "actuated DOF"), ("height", "standing height [m]"), ("gait_speed", "gait top speed [m/s]")]
    for key, label in rows:
        a, b = metrics["ants"][key], metrics["bugs"][key]
        print(f"{label:<22}{a:>10.3f}{b:>10.3f}{b / a:>9.2f}")
    print(f"gait settings of the top speed: ant {metrics['ants']['gait']}, bug {metrics['bugs']['gait']}")
    path = plot_figure1(metrics, out, profile=cfg.profile, overrides=overrides)
    result["chart"] = str(path)
    print(f"chart: {path}")
    if limits:
        from eama.envs import make_env
        from eama.envs.limits import format_excess, limit_excess

        env = make_env("3a2b", num_envs=16, seed=seed, **arena)
        result["limit_excess"] = limit_excess(env, steps=300, seed=seed)
        env.close()
        print("joints past their limits, 3a2b, 16 worlds x 300 steps of uniform random actions:")
        print("\n".join(format_excess(result["limit_excess"])))
    if balance:
        groups = {n: group_push_resistance(n, cfg=cfg) for n in (1, 2, 3)}
        pushes = [push_contest(n, cfg=cfg) for n in tqdm((1, 2, 3), desc="push contests", leave=False, file=sys.stderr)]
        arenas = [arena_contest(s, episodes=episodes, seed=seed, ants=strategy, **arena)
                  for s, strategy in ARENA_CONTESTS]
        result["group_push"], result["push_contests"], result["arena_contests"] = groups, pushes, arenas
        bug_push = metrics["bugs"]["push"]
        print("static team push test (force to move a column of standing ants 0.15 m) vs the bug's push resistance:")
        for n, f in groups.items():
            verdict = "ants hold" if f > 1.05 * bug_push else ("even" if f > 0.95 * bug_push else "bug wins")
            print(f"  {n} ant(s): {f:5.1f} N vs bug {bug_push:5.1f} N  ({f / bug_push:.2f}x: {verdict})")
        print("push contest (no ring, 6 s, everybody walks at the other team): bug displacement, > 0 = pushed back")
        for p in pushes:
            print(f"  {p['num_ants']} ant(s) vs 1 bug: bug dx = {p['bug_dx']:+.2f} m")
        print(f"arena episodes ({episodes} per scenario, seed {seed}, scripted ChasePolicy; bugs chase): wins")
        for r in arenas:
            print(f"  {r['scenario']} ants {r['ants_strategy']:<5}: ants {r['ants']}, bugs {r['bugs']}, "
                  f"draws {r['draw']}, mean length {r['mean_length']:.0f} steps")
    return result
