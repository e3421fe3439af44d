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
