"""Vectorised observations: per-agent quantities -> one pool -> one gather into the A.7 layout.

No Python loop over agents or envs on the hot path: a handful of batched index/arith ops
build a pool [B, P] of every quantity any agent can see, and a single precomputed index
[A, D] (derived from `eama.envs.layout`) gathers all agents' observations at once.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from eama.envs.config import EnvConfig
from eama.envs.layout import agent_order, observation_layout, observation_size
from eama.envs.world import World


@dataclass
class Quantities:
    """Per-agent physical quantities after a step (global agent order). Shapes [B, A, ...]."""

    pos: torch.Tensor  # [B, A, 3]
    quat: torch.Tensor  # [B, A, 4] w first
    linvel: torch.Tensor  # [B, A, 3] world frame
    angvel: torch.Tensor  # [B, A, 3] world frame
    joint_pos: torch.Tensor  # [B, J] scaled to [-1, 1], all agents' joints in global order
    joint_vel: torch.Tensor  # [B, J] x dof_velocity_scale
    dist: torch.Tensor  # [B, A] R(t) - |xy|
    flag: torch.Tensor  # [B, A] torso below termination height (0/1)

    @property
    def xy(self) -> torch.Tensor:
        return self.pos[..., :2]


def quat_rotate(quat: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate v by unit quaternion (w, x, y, z): v + w t + u x t with t = 2 u x v."""
    w, u = quat[..., :1], quat[..., 1:]
    t = 2.0 * torch.cross(u, v, dim=-1)
    return v + w * t + torch.cross(u, t, dim=-1)


class ObservationBuilder:
    def __init__(self, world: World, cfg: EnvConfig) -> None:
        agents = world.agents
        A = len(agents)
        self.num_agents = A
        qo, vo = world.qpos_offset, world.qvel_offset
        self.root_pos = torch.as_tensor(np.stack([qo + a.qpos[:3] for a in agents]))  # [A, 3]
        self.root_quat = torch.as_tensor(np.stack([qo + a.qpos[3:7] for a in agents]))  # [A, 4]
        self.root_linvel = torch.as_tensor(np.stack([vo + a.qvel[:3] for a in agents]))
        self.root_angvel = torch.as_tensor(np.stack([vo + a.qvel[3:6] for a in agents]))
        self.joint_qpos = torch.as_tensor(np.concatenate([qo + a.qpos[7:] for a in agents]))  # [J]
        self.joint_qvel = torch.as_tensor(np.concatenate([vo + a.qvel[6:] for a in agents]))
        ranges = np.concatenate([a.joint_range for a in agents])
        self.joint_lo = torch.as_tensor(ranges[:, 0])
        self.joint_span = torch.as_tensor(ranges[:, 1] - ranges[:, 0])
        self.vel_scale = cfg.arena.dof_velocity_scale
        self.term_height = torch.tensor([cfg.agent_config(a.team).termination_height for a in agents])
        J = int(self.joint_qpos.numel())
        joint_offset = np.cumsum([0] + [len(a.qpos) - 7 for a in agents])
        self.index = self._gather_index(cfg, A, J, joint_offset)  # [A, D]
        self.obs_dim = observation_size(cfg.num_ants, cfg.num_bugs)

    def to(self, device: torch.device) -> "ObservationBuilder":
        """Every index and constant onto `device` (the simulator's), in place."""
        for name, value in vars(self).items():
            if isinstance(value, torch.Tensor):
                setattr(self, name, value.to(device))
        return self

    @staticmethod
    def _gather_index(cfg: EnvConfig, A: int, J: int, joint_offset: np.ndarray) -> torch.Tensor:
        """Map every (observer, obs index) to its slot in the pool built by `pool`."""
        base = {"pos": 0, "quat": 3 * A, "linvel": 7 * A, "angvel": 10 * A, "jpos": 13 * A,
                "jvel": 13 * A + J, "dist": 13 * A + 2 * J, "radius": 14 * A + 2 * J,
                "flag": 14 * A + 2 * J + 1, "rel": 15 * A + 2 * J + 1}
        width = {"pos": 3, "quat": 4, "linvel": 3, "angvel": 3, "dist": 1, "flag": 1, "radius": 0}
        rows = []
        for team, i in agent_order(cfg.num_ants, cfg.num_bugs):
            row = []
            for entry in observation_layout(cfg.num_ants, cfg.num_bugs, team, i):
                kind = entry.source[0]
                if kind in ("jpos", "jvel"):
                    _, g, k = entry.source
                    row.append(base[kind] + int(joint_offset[g]) + k)
                elif kind == "rel":
                    _, me, g, c = entry.source
                    row.append(base[kind] + (me * A + g) * 2 + c)
                else:
                    _, g, c = entry.source
                    row.append(base[kind] + width[kind] * g + c)
            rows.append(row)
        return torch.tensor(rows, dtype=torch.long)

    def quantities(self, state: torch.Tensor, radius: torch.Tensor) -> Quantities:
        """state [B, nstate] float64 (full physics), radius [B] -> per-agent quantities."""
        pos = state[:, self.root_pos]
        quat = state[:, self.root_quat]
        # Free-joint angular velocity is in the body frame; the layout wants the world frame.
        angvel = quat_rotate(quat, state[:, self.root_angvel])
        joint_pos = 2.0 * (state[:, self.joint_qpos] - self.joint_lo) / self.joint_span - 1.0
        dist = radius[:, None] - pos[..., :2].norm(dim=-1)
        return Quantities(pos=pos, quat=quat, linvel=state[:, self.root_linvel], angvel=angvel, joint_pos=joint_pos,
                          joint_vel=state[:, self.joint_qvel] * self.vel_scale, dist=dist,
                          flag=(pos[..., 2] < self.term_height).to(state.dtype))

    def observe(self, q: Quantities, radius: torch.Tensor) -> torch.Tensor:
        """-> [B, A, D] float32: every agent's observation in the paper's layout."""
        B = radius.shape[0]
        xy = q.pos[..., :2]
        rel = xy[:, :, None, :] - xy[:, None, :, :]  # [B, A, A, 2]: observer xy minus other xy
        pool = torch.cat([q.pos.reshape(B, -1), q.quat.reshape(B, -1), q.linvel.reshape(B, -1),
                          q.angvel.reshape(B, -1), q.joint_pos, q.joint_vel, q.dist, radius[:, None], q.flag,
                          rel.reshape(B, -1)], dim=1).to(torch.float32)
        return pool[:, self.index.reshape(-1)].reshape(B, self.num_agents, -1)
