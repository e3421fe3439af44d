"""The index tables and constant poses the arena builds once from its world: which agent owns each
state entry, the team slices, the action-to-target map, sensors, and every agent's neutral and
parking pose. A part of SumoEnv (eama.envs.arena), kept apart because it is set-up, not the game.
"""
from __future__ import annotations

import math

import numpy as np
import torch

from eama.envs.settings import TEAMS

PARK_RADIUS = 40.0  # [m] where eliminated agents are parked (further for rings wider than 15 m)


class IndexTables:
    """SumoEnv's set-up of its tables (needs self.world, self.num_agents, self.team_sizes, self.cfg
    and self._dev)."""

    def _init_indices(self) -> None:
        known = set(vars(self))
        world, A = self.world, self.num_agents
        qo, vo = world.qpos_offset, world.qvel_offset
        ctrl = np.concatenate([a.ctrl for a in world.agents])
        if not np.array_equal(ctrl, np.arange(world.model.nu)):
            raise RuntimeError("actuators must follow the agents' joint order")
        # Which agent owns each state entry (-1: time and anything not an agent's qpos/qvel).
        owner = np.full(world.nstate, -1)
        for g, a in enumerate(world.agents):
            owner[qo + a.qpos] = g
            owner[vo + a.qvel] = g
        self._state_owner = torch.as_tensor(owner)
        self._agent_state = self._state_owner >= 0
        ranges = np.concatenate([a.joint_range for a in world.agents])
        self._joint_lo = torch.as_tensor(ranges[:, 0])
        self._joint_hi = torch.as_tensor(ranges[:, 1])
        # Action -1..1 -> these targets, affine; MuJoCo then saturates them at the actuators' ctrlrange.
        action_ranges = np.concatenate([a.action_range for a in world.agents])
        self._ctrl_lo = torch.as_tensor(action_ranges[:, 0])
        self._ctrl_span = torch.as_tensor(action_ranges[:, 1] - action_ranges[:, 0])
        joints_of = [len(a.ctrl) for a in world.agents]
        self._joint_owner = torch.as_tensor(np.repeat(np.arange(A), joints_of))
        # Team slices in global agent order and in the global joint vector.
        self._team_agents, self._team_joints, start, jstart = {}, {}, 0, 0
        for team in TEAMS:
            n = self.team_sizes[team]
            nj = len(world.team_agents(team)[0].ctrl)
            self._team_agents[team] = slice(start, start + n)
            self._team_joints[team] = (slice(jstart, jstart + n * nj), nj)
            start, jstart = start + n, jstart + n * nj
        self.act_dims = {t: self._team_joints[t][1] for t in TEAMS}
        # Sensor i is the actuator force of actuator i (same order in both MJCF files).
        sens = [world.model.sensor(world.model.actuator(i).name).adr[0] for i in range(world.model.nu)]
        self._torque_sensor = torch.as_tensor(sens)
        self._qpos_idx = torch.as_tensor(np.concatenate([qo + a.qpos for a in world.agents]))
        self._qvel_idx = torch.as_tensor(np.concatenate([vo + a.qvel for a in world.agents]))
        self._root_qpos = torch.as_tensor(np.stack([qo + a.qpos[:7] for a in world.agents]))  # [A, 7]
        self._qpos_owner = self._state_owner[self._qpos_idx]
        self._qvel_owner = self._state_owner[self._qvel_idx]
        self._init_poses()
        for name in set(vars(self)) - known:  # every index and constant made here, onto the game's device
            if isinstance(getattr(self, name), torch.Tensor):
                setattr(self, name, getattr(self, name).to(self._dev))

    def _init_poses(self) -> None:
        """Every agent's neutral pose, parking pose and reset noise, in the global joint order."""
        world, A = self.world, self.num_agents
        # Neutral pose (mid joint range, or 0 clamped to the range) and the parking pose of every
        # agent, well outside the ring.
        self.park_radius = max(PARK_RADIUS, 2.0 * self.cfg.arena.radius + 10.0)
        park, neutral = [], []
        for g, a in enumerate(world.agents):
            if self.cfg.agent_config(a.team).neutral == "mid":
                mid = a.joint_range.mean(1)
            else:
                mid = np.clip(0.0, a.joint_range[:, 0], a.joint_range[:, 1])
            angle = 2 * math.pi * g / A
            park.append(np.concatenate([[self.park_radius * math.cos(angle), self.park_radius * math.sin(angle),
                                         self.cfg.agent_config(a.team).spawn_height, 1, 0, 0, 0], mid]))
            neutral.append(mid)
        self._park_qpos = torch.as_tensor(np.concatenate(park))
        self._neutral_joints = torch.as_tensor(np.concatenate(neutral))
        self._spawn_height = torch.tensor([self.cfg.agent_config(a.team).spawn_height for a in world.agents],
                                          dtype=torch.float64)
        self._joint_noise = torch.tensor([self.cfg.agent_config(a.team).joint_noise for a in world.agents],
                                         dtype=torch.float64)[self._joint_owner]
        self._joint_vel_noise = torch.tensor([self.cfg.agent_config(a.team).joint_vel_noise for a in world.agents],
                                             dtype=torch.float64)[self._joint_owner]
        self._has_vel_noise = bool((self._joint_vel_noise > 0).any())
