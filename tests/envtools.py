"""Helpers for environment tests: place agents by hand in the physics state."""
from __future__ import annotations

import math

import torch
from tensordict import TensorDict

from eama.envs import SumoEnv


def place(env: SumoEnv, env_id: int, agent: int, x: float, y: float, z: float | None = None,
          yaw: float = 0.0) -> None:
    """Put agent `agent` (global index: ants first, then bugs) at (x, y, z) with a yaw, at rest."""
    a = env.world.agents[agent]
    s = env.sim.state_t[env_id]
    qo, vo = env.world.qpos_offset, env.world.qvel_offset
    z = env.cfg.agent_config(a.team).spawn_height if z is None else z
    s[qo + a.qpos[:7]] = torch.tensor([x, y, z, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)], dtype=torch.float64)
    s[vo + a.qvel] = 0.0
    env.prev_xy[env_id, agent] = torch.tensor([x, y], dtype=torch.float64)


def zero_actions(env: SumoEnv) -> TensorDict:
    td = env.action_spec.zero()
    return td


def step(env: SumoEnv, td: TensorDict | None = None) -> TensorDict:
    """One env step with the given (or zero) actions; returns the "next" sub-TensorDict."""
    td = zero_actions(env) if td is None else td
    return env.step(td)["next"]


def ant_servo_forces(env: SumoEnv, action, joint_vel: float = 0.3):
    """One forward pass of the 2a1b model with every torso upright at the origin, ant 0's joints at
    0.05 rad inside a hand-picked pose (0.1 clamped to each range) moving at `joint_vel`, and its
    servos given `action`: (actuator forces of ant 0, its joint positions, the agent index)."""
    import mujoco
    import numpy as np

    m = env.world.model
    d = mujoco.MjData(m)
    d.qpos[:] = 0
    for a in env.world.agents:
        d.qpos[a.qpos[3]] = 1.0  # the torso quaternion's w: upright
    ant = env.world.agents[0]
    q = np.clip(0.1, *ant.joint_range.T) + 0.05
    d.qpos[ant.qpos[7:]] = q
    d.qvel[ant.qvel[6:]] = joint_vel
    d.ctrl[ant.ctrl] = action
    mujoco.mj_forward(m, d)
    return d.actuator_force[ant.ctrl].copy(), q, ant
