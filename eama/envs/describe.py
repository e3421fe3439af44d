"""Measure the Ant and the Bug in simulation (Figure 1 of the paper) and the team balance.

    python -m eama.envs.describe [--profile authors|paper] [--out outputs/agents.png] [--episodes 8]
                                 [--no-balance] [--json PATH]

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
cycle frequencies, heading held by yaw feedback).

Balance:
- static team push test: the force that moves a column of 1, 2, 3 standing ants 0.15 m, against
  the bug's push resistance;
- full arena episodes (`make_env`, shrinking ring, all rules) in 1a1b, 2a1b, 3a1b and 3a2b with
  every agent running the scripted `ChasePolicy` (walk at the nearest living opponent; also
  3a1b with the ants holding the centre): win counts;
- a ring-free push contest (a column of ants against one bug, everybody walking at the other
  team): how far the bug is pushed back in 6 s.
"""
from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import math
import platform
import sys
from pathlib import Path

import mujoco
import numpy as np

from eama.envs import gaits
from eama.envs.config import AgentConfig, EnvConfig, PhysicsConfig

PUSH_DISPLACEMENT = 0.15  # [m] displacement that counts as "pushed"
PUSH_RATE = 10.0  # [N/s] force ramp: slow enough to be quasi-static (halving it moves the result < 5%)
GAIT_FREQS = (1.0, 1.5, 2.0, 3.0)  # [Hz] cycle frequencies tried for the top speed
GAIT_LIFTS = (0.3, 0.6)  # foot lift fractions tried for the top speed
METRICS = (  # key, label, unit
    ("mass", "mass", "kg"),
    ("footprint", "footprint radius", "m"),
    ("total_torque", "total torque", "N m"),
    ("joint_speed", "peak joint speed", "rad/s"),
    ("push", "push resistance", "N"),
)
TYPE_NAMES = {"ants": "Ant", "bugs": "Bug"}
# (scenario, ants' scripted strategy) of the balance episodes; the bugs always chase.
ARENA_CONTESTS = (("1a1b", "chase"), ("2a1b", "chase"), ("3a1b", "chase"), ("3a2b", "chase"), ("3a1b", "hold"))


# ---------------------------------------------------------------------------- one-agent worlds
def single_agent_model(agent: AgentConfig, physics: PhysicsConfig | None = None) -> mujoco.MjModel:
    """A floor plus one agent, built exactly like an arena agent (prefix "a/")."""
    from eama.envs.world import agent_spec  # the arena's own per-agent construction

    physics = physics or PhysicsConfig()
    spec = mujoco.MjSpec()
    spec.option.timestep = physics.timestep
    spec.option.integrator = {"euler": mujoco.mjtIntegrator.mjINT_EULER,
                              "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                              "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                              "rk4": mujoco.mjtIntegrator.mjINT_RK4}[physics.integrator]
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[50, 50, 0.1], contype=1,
                            conaffinity=1, condim=3, friction=[1, 0.5, 0.5])
    spec.attach(agent_spec(agent), prefix="a/", frame=spec.worldbody.add_frame())
    return spec.compile()


class _Rig:
    """One agent on the floor, stepped at the arena's control rate."""

    def __init__(self, agent: AgentConfig, physics: PhysicsConfig | None = None) -> None:
        self.physics = physics or PhysicsConfig()
        self.agent = agent
        self.model = single_agent_model(agent, self.physics)
        self.data = mujoco.MjData(self.model)
        self.layout = gaits.leg_layout(self.model, "a/", self.model.jnt_range[1:], self.model.actuator_ctrlrange)
        self.torso = self.model.body("a/torso").id
        self.dt = self.physics.timestep * self.physics.substeps

    def reset(self) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[2] = self.agent.spawn_height
        self.data.qpos[7:] = gaits.standing_pose(self.layout)
        mujoco.mj_forward(self.model, self.data)

    def step(self, ctrl: np.ndarray) -> None:
        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=self.physics.substeps)

    def settle(self, seconds: float = 1.0) -> None:
        stand = gaits.standing_pose(self.layout)
        for _ in range(int(round(seconds / self.dt))):
            self.step(stand)


def footprint_radius(model: mujoco.MjModel, data: mujoco.MjData, torso: int) -> float:
    """Largest planar distance from the torso centre to a point of any geom (spheres, capsules)."""
    centre = data.xpos[torso, :2]
    best = 0.0
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0:  # the floor
            continue
        radius = model.geom_size[g, 0]
        pos = data.geom_xpos[g]
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2] * model.geom_size[g, 1]
            ends = [pos + axis, pos - axis]
        else:
            ends = [pos]
        for p in ends:
            best = max(best, float(np.linalg.norm(p[:2] - centre)) + radius)
    return best


def measure_push(rig: _Rig, direction: float = 0.0, max_force: float = 200.0) -> float:
    """Force [N] at which a slowly ramped horizontal push has moved the standing torso 0.15 m."""
    rig.reset()
    rig.settle(1.0)
    d = rig.data
    start = d.xpos[rig.torso, :2].copy()
    unit = np.array([math.cos(direction), math.sin(direction), 0.0])
    stand = gaits.standing_pose(rig.layout)
    force = 0.0
    while force < max_force:
        force += PUSH_RATE * rig.dt
        d.xfrc_applied[rig.torso, :3] = force * unit
        rig.step(stand)
        if np.linalg.norm(d.xpos[rig.torso, :2] - start) >= PUSH_DISPLACEMENT:
            d.xfrc_applied[:] = 0
            return force
    d.xfrc_applied[:] = 0
    raise RuntimeError(f"push test: {max_force} N did not move the agent {PUSH_DISPLACEMENT} m")


def measure_joint_speed(rig: _Rig, seconds: float = 0.5) -> float:
    """Mean over hips of the peak hip speed [rad/s] after a limit-to-limit step of every hip target."""
    rig.reset()
    lay = rig.layout
    start = gaits.standing_pose(lay)
    start[lay.hip] = lay.lo[lay.hip]
    for _ in range(int(round(1.0 / rig.dt))):  # settle with the hips at their lower limits
        rig.step(start)
    goal = start.copy()
    goal[lay.hip] = lay.hi[lay.hip]
    hip_dof = 6 + lay.hip  # free joint first, then the joints in order
    peak = np.zeros(len(lay.hip))
    for _ in range(int(round(seconds / rig.physics.timestep))):  # sample every physics step
        rig.data.ctrl[:] = goal
        mujoco.mj_step(rig.model, rig.data)
        peak = np.maximum(peak, np.abs(rig.data.qvel[hip_dof]))
    return float(peak.mean())


def measure_gait_speed(rig: _Rig, freq: float, lift: float, heading: float, seconds: float = 3.0) -> float:
    """Mean speed [m/s] along a world heading after 1 s, heading held by yaw feedback."""
    rig.reset()
    d = rig.data
    stand = gaits.standing_pose(rig.layout)
    xy = []
    n = int(round(seconds / rig.dt))
    for k in range(n):
        t = k * rig.dt
        if t < 0.5:
            ctrl = stand
        else:
            yaw = gaits.yaw_of(d.qpos[3:7])
            ctrl = gaits.gait_targets(rig.layout, np.array([t]), np.array([heading - yaw]), freq=freq, lift=lift)[0]
        rig.step(ctrl)
        xy.append(d.qpos[:2].copy())
    i1 = int(round(1.0 / rig.dt))
    v = (xy[-1] - xy[i1]) / ((n - 1 - i1) * rig.dt)
    return float(v @ np.array([math.cos(heading), math.sin(heading)]))


def top_speed(rig: _Rig) -> tuple[float, dict]:
    """Best (over GAIT_FREQS x GAIT_LIFTS) of the worse of two headings: a speed it holds in any direction."""
    best, arg = -np.inf, {}
    for freq in GAIT_FREQS:
        for lift in GAIT_LIFTS:
            v = min(measure_gait_speed(rig, freq, lift, h) for h in (0.0, 2.0))
            if v > best:
                best, arg = v, {"freq": freq, "lift": lift}
    return best, arg


def agent_metrics(agent: AgentConfig, physics: PhysicsConfig | None = None, gait: bool = True) -> dict:
    rig = _Rig(agent, physics)
    m = rig.model
    rig.reset()
    rig.settle(1.0)
    out = {
        "dof": int(m.nu),
        "mass": float(m.body_subtreemass[rig.torso]),
        "footprint": footprint_radius(m, rig.data, rig.torso),
        "height": float(rig.data.xpos[rig.torso, 2]),
        "total_torque": total_torque(m),
        "joint_speed": measure_joint_speed(rig),
        "push": float(np.mean([measure_push(rig, a) for a in (0.0, math.pi / 4)])),
    }
    if gait:
        out["gait_speed"], out["gait"] = top_speed(rig)
    return out


def total_torque(model: mujoco.MjModel) -> float:
    """Sum over actuators of the largest torque each can give: its force limit, or, unbounded,
    kp x the largest |target - joint angle| its target range and joint range allow."""
    total = 0.0
    for i in range(model.nu):
        if model.actuator_forcelimited[i]:
            total += float(np.abs(model.actuator_forcerange[i]).max())
        else:
            lo, hi = model.actuator_ctrlrange[i]
            jlo, jhi = model.jnt_range[model.actuator_trnid[i, 0]]
            total += float(model.actuator_gainprm[i, 0] * max(abs(hi - jlo), abs(jhi - lo)))
    return total


# ---------------------------------------------------------------------------- balance
def arena_contest(scenario: str, episodes: int = 8, seed: int = 0, ants: str = "chase", bugs: str = "chase",
                  **overrides) -> dict:
    """Full arena episodes, every agent on the scripted ChasePolicy with its team's strategy; outcome counts."""
    from torchrl.envs.utils import ExplorationType

    from eama.envs import OUTCOME_ANTS, OUTCOME_BUGS, OUTCOME_DRAW, make_env
    from eama.envs.episodes import play  # one counted episode per world, physics resets skipped

    env = make_env(scenario, num_envs=episodes, seed=seed, **overrides)
    try:
        policy = gaits.ChasePolicy(env, strategies={"ants": ants, "bugs": bugs})
        results = play(env, policy, episodes, exploration=ExplorationType.DETERMINISTIC,
                       progress=f"arena {scenario}").results
    finally:
        env.close()
    count = collections.Counter(r["outcome"] for r in results)
    mean_length = sum(r["length"] for r in results) / len(results) if results else float("nan")
    return {"scenario": scenario, "episodes": episodes, "ants_strategy": ants, "bugs_strategy": bugs,
            "ants": count[OUTCOME_ANTS], "bugs": count[OUTCOME_BUGS], "draw": count[OUTCOME_DRAW],
            "mean_length": float(mean_length)}


def group_push_resistance(num_ants: int, spacing: float = 1.0, cfg: EnvConfig | None = None,
                          max_force: float = 300.0) -> float:
    """Static team push test: `num_ants` standing ants in a column (torsos `spacing` apart, legs just
    touching), a slowly ramped horizontal force on the front ant pushing it into the others; the
    force [N] at which the REAR ant has moved 0.15 m (the whole column gives way)."""
    from eama.envs.world import build_world

    cfg = dataclasses.replace(cfg or EnvConfig(), num_ants=num_ants, num_bugs=1)
    world = build_world(cfg)
    m = world.model
    d = mujoco.MjData(m)
    prefix = {"ants": "ant", "bugs": "bug"}
    layouts = [gaits.leg_layout(m, f"{prefix[a.team]}{a.index}/", a.joint_range, a.ctrl_range) for a in world.agents]
    for a, lay in zip(world.agents, layouts):
        if a.team == "ants":
            pos = [-a.index * spacing, 0.0, cfg.ant.spawn_height]
        else:
            pos = [30.0, 0.0, cfg.bug.spawn_height]  # the world needs a bug: keep it far away
        d.qpos[a.qpos[:3]] = pos
        d.qpos[a.qpos[3:7]] = [1, 0, 0, 0]
        d.qpos[a.qpos[7:]] = gaits.standing_pose(lay)
    d.ctrl[:] = np.concatenate([gaits.standing_pose(lay) for lay in layouts])
    mujoco.mj_step(m, d, nstep=int(round(1.0 / cfg.physics.timestep)))  # settle 1 s
    front, rear = world.agents[0].torso, world.agents[num_ants - 1].torso
    start = d.xpos[rear, :2].copy()
    dt = cfg.physics.timestep * cfg.physics.substeps
    force = 0.0
    while force < max_force:
        force += PUSH_RATE * dt
        d.xfrc_applied[front, :3] = [-force, 0.0, 0.0]
        mujoco.mj_step(m, d, nstep=cfg.physics.substeps)
        if np.linalg.norm(d.xpos[rear, :2] - start) >= PUSH_DISPLACEMENT:
            return force
    raise RuntimeError(f"group push test: {max_force} N did not move a column of {num_ants} ants")


def push_contest(num_ants: int, seconds: float = 6.0, cfg: EnvConfig | None = None) -> dict:
    """No ring: ants in a column (a train, each pushing the one ahead) at x = -gap - i spacing,
    facing one bug at the origin, all walking at the other team (+x / -x). Returns the bug's x
    displacement after `seconds` (> 0: the ants push it back)."""
    from eama.envs.world import build_world

    cfg = cfg or EnvConfig()
    cfg = dataclasses.replace(cfg, num_ants=num_ants, num_bugs=1)
    world = build_world(cfg)
    m = world.model
    d = mujoco.MjData(m)
    prefix = {"ants": "ant", "bugs": "bug"}
    layouts = [gaits.leg_layout(m, f"{prefix[a.team]}{a.index}/", a.joint_range, a.ctrl_range) for a in world.agents]
    bug = world.agents[-1]
    gap = 1.1  # torso to torso [m]: legs nearly touching
    spacing = 1.35  # ant to ant along the column: legs (footprint radius 0.65) just clear
    for a, lay in zip(world.agents, layouts):
        q = a.qpos
        if a.team == "ants":
            d.qpos[q[:3]] = [-gap - a.index * spacing, 0.0, cfg.ant.spawn_height]
        else:
            d.qpos[q[:3]] = [0.0, 0.0, cfg.bug.spawn_height]
        d.qpos[q[3:7]] = [1, 0, 0, 0]
        d.qpos[q[7:]] = gaits.standing_pose(lay)
    mujoco.mj_forward(m, d)
    dt = cfg.physics.timestep * cfg.physics.substeps
    x0 = d.qpos[bug.qpos[0]]
    for k in range(int(round(seconds / dt))):
        t = k * dt
        for a, lay in zip(world.agents, layouts):
            yaw = gaits.yaw_of(d.qpos[a.qpos[3:7]])
            heading = 0.0 if a.team == "ants" else math.pi
            d.ctrl[a.ctrl] = gaits.gait_targets(lay, np.array([t]), np.array([heading - yaw]),
                                                **gaits.GAIT_PARAMS[a.team])[0]
        mujoco.mj_step(m, d, nstep=cfg.physics.substeps)
    return {"num_ants": num_ants, "bug_dx": float(d.qpos[bug.qpos[0]] - x0), "seconds": seconds}


# ---------------------------------------------------------------------------- chart
def plot_figure1(metrics: dict[str, dict], out: str | Path, profile: str | None = None) -> Path:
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
    fig.suptitle(f"Ant vs Bug, measured in simulation{where} (radar: each metric / the larger of the two)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


# ---------------------------------------------------------------------------- CLI
def machine_info() -> str:
    import os

    return f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()}, mujoco {mujoco.__version__}"


def describe(out: str | Path = "outputs/agents.png", episodes: int = 16, balance: bool = True,
             cfg: EnvConfig | None = None, seed: int = 0) -> dict:
    from tqdm import tqdm

    cfg = cfg or EnvConfig()
    metrics = {}
    for team in tqdm(("ants", "bugs"), desc="agent metrics", leave=False, file=sys.stderr):
        metrics[team] = agent_metrics(cfg.agent_config(team), cfg.physics)
    result = {"machine": machine_info(), "profile": cfg.profile, "metrics": metrics,
              "config": {t: dataclasses.asdict(cfg.agent_config(t)) for t in ("ants", "bugs")}}
    print(f"machine: {result['machine']}; arena profile: {cfg.profile}")
    print(f"{'metric':<22}{'Ant':>10}{'Bug':>10}{'Bug/Ant':>9}")
    rows = [(k, f"{label} [{unit}]") for k, label, unit in METRICS]
    rows += [("dof", "actuated DOF"), ("height", "standing height [m]"), ("gait_speed", "gait top speed [m/s]")]
    for key, label in rows:
        a, b = metrics["ants"][key], metrics["bugs"][key]
        print(f"{label:<22}{a:>10.3f}{b:>10.3f}{b / a:>9.2f}")
    print(f"gait settings of the top speed: ant {metrics['ants']['gait']}, bug {metrics['bugs']['gait']}")
    path = plot_figure1(metrics, out, profile=cfg.profile)
    result["chart"] = str(path)
    print(f"chart: {path}")
    if balance:
        groups = {n: group_push_resistance(n, cfg=cfg) for n in (1, 2, 3)}
        pushes = [push_contest(n, cfg=cfg) for n in tqdm((1, 2, 3), desc="push contests", leave=False, file=sys.stderr)]
        arenas = [arena_contest(s, episodes=episodes, seed=seed, ants=strategy, profile=cfg.profile)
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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m eama.envs.describe", description=__doc__.split("\n")[0])
    from eama.envs.profiles import DEFAULT_PROFILE, PROFILES

    parser.add_argument("--profile", default=DEFAULT_PROFILE, choices=list(PROFILES), help="arena profile")
    parser.add_argument("--out", default="outputs/agents.png", help="where to save the Figure-1 chart (PNG)")
    parser.add_argument("--episodes", type=int, default=16, help="arena episodes per balance scenario")
    parser.add_argument("--seed", type=int, default=0, help="seed of the arena episodes")
    parser.add_argument("--no-balance", action="store_true", help="skip the balance contests")
    parser.add_argument("--json", default=None, help="also write all numbers to this JSON file")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    result = describe(args.out, episodes=args.episodes, balance=not args.no_balance, seed=args.seed,
                      cfg=EnvConfig(profile=args.profile))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2, default=str))


if __name__ == "__main__":
    main()
