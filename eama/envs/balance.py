"""Team balance of the Ants and the Bugs (`python -m eama.describe`): how many ants hold one bug.

- `group_push_resistance`: the force that moves a column of standing ants 0.15 m (the static team
  push test, against the bug's push resistance of eama.envs.measurements);
- `push_contest`: no ring, a column of ants walking into one bug; how far the bug is pushed back;
- `arena_contest`: full arena episodes (`make_env`, all rules), every agent on the scripted
  `ChasePolicy`; win counts (ARENA_CONTESTS: the scenarios and ants' strategies describe plays).
"""
from __future__ import annotations

import collections
import dataclasses
import math

import mujoco
import numpy as np

from eama.envs import gaits
from eama.envs.config import EnvConfig
from eama.envs.measurements import PUSH_DISPLACEMENT, PUSH_RATE

# (scenario, ants' scripted strategy) of the balance episodes; the bugs always chase.
ARENA_CONTESTS = (("1a1b", "chase"), ("2a1b", "chase"), ("3a1b", "chase"), ("3a2b", "chase"), ("3a1b", "hold"))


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
    layouts = [gaits.leg_layout(m, f"{prefix[a.team]}{a.index}/", a.joint_range, a.action_range) for a in world.agents]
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
    layouts = [gaits.leg_layout(m, f"{prefix[a.team]}{a.index}/", a.joint_range, a.action_range) for a in world.agents]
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
