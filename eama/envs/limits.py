"""How far joints pass their limits: a rollout measurement any arena and any policy can take.

A PhysX articulation (the authors' simulator) holds a joint limit as a hard constraint; MuJoCo's
limits are soft, so an arena can bend its bodies without saying so. `limit_excess` plays an env
(random actions, or any `act(tensordict) -> tensordict`) and measures, per team, over the live
agent-steps (the agent in play before and after the step):

- excess: how far the agent's worst joint is past its limit after the control step, in degrees
  and as a share of that joint's half-range (0 inside the range); p50 / p99 / max, and the share
  of agent-steps past 5% and past 10% of the half-range;
- hit speed: |joint velocity| at the physics step in which a joint crosses its limit from inside
  (how hard joints arrive at their limits), p50 / p99;
- deepest contact penetration [mm] on a sample of states, and physics resets.

`python -m eama.describe` prints it for random actions; experiments/scripts/limit_study.py compares
settings and trained policies (docs/environment.md, the limits row).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Optional

import mujoco
import numpy as np
import torch
from tensordict import TensorDictBase

from eama.envs.settings import TEAMS

Act = Callable[[TensorDictBase], TensorDictBase]


def random_actions(env, seed: int = 0) -> Act:
    """Uniform actions in [-1, 1] for every agent, from their own generator."""
    g = torch.Generator().manual_seed(seed)

    def act(td: TensorDictBase) -> TensorDictBase:
        for team in TEAMS:
            td[team, "action"] = torch.rand(env.action_spec[team, "action"].shape, generator=g) * 2 - 1
        return td

    return act


def deepest_penetration(env, data: mujoco.MjData, samples: int = 8) -> float:
    """The deepest contact penetration [m] over about `samples` of the env's worlds in their current
    state (recomputed in `data`, a scratch MjData of the env's model)."""
    deepest = 0.0
    for b in range(0, env.num_envs, max(1, env.num_envs // samples)):
        mujoco.mj_setState(env.world.model, data, env.sim.state[b], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(env.world.model, data)
        if data.ncon:
            deepest = max(deepest, float(-np.min(data.contact.dist[: data.ncon])))
    return deepest


def _quantile(x: torch.Tensor, q: float) -> float:
    return float(torch.quantile(x, q)) if x.numel() else 0.0


@dataclass
class _Joints:
    """The env's actuated joints: their limits, where their state lies, and whose they are."""
    lo: torch.Tensor
    hi: torch.Tensor
    qpos: torch.Tensor  # state indices of the joint positions
    qvel: torch.Tensor  # ... and velocities
    owner: torch.Tensor  # [J] global agent index
    agent_team: torch.Tensor  # [A] team index (TEAMS order)

    @classmethod
    def of(cls, env) -> _Joints:
        agent_team = torch.cat([torch.full((env.team_sizes[t],), i) for i, t in enumerate(TEAMS)])
        return cls(env._joint_lo, env._joint_hi, env.obs_builder.joint_qpos, env.obs_builder.joint_qvel,
                   env._joint_owner, agent_team)

    def hit_speeds(self, env, q_before: torch.Tensor, alive_before: torch.Tensor) -> dict[str, torch.Tensor]:
        """Per team, |joint velocity| at each physics step of the last control step in which a joint of
        an agent in play crossed its limit from inside."""
        lo, hi, B = self.lo, self.hi, env.num_envs
        sub = torch.from_numpy(env.sim._out_state)  # [B, substeps, nstate]: every physics step of this control step
        qs, vs = sub[..., self.qpos], sub[..., self.qvel]
        inside = (qs >= lo) & (qs <= hi)
        was_inside = torch.cat([((q_before >= lo) & (q_before <= hi))[:, None], inside[:, :-1]], 1)
        crossing = was_inside & ~inside
        crossing &= alive_before.gather(1, self.owner.expand(B, -1))[:, None]  # only agents in play
        speed, team_of = vs.abs()[crossing], self.agent_team[self.owner].expand_as(crossing)[crossing]
        return {team: speed[team_of == i] for i, team in enumerate(TEAMS)}

    def worst_excess(self, q: torch.Tensor, num_agents: int) -> tuple[torch.Tensor, torch.Tensor]:
        """[B, A] how far each agent's worst joint is past its limit at positions `q`: as a share of
        that joint's half-range, and in radians (0 inside the range)."""
        B, owner = q.shape[0], self.owner.expand(q.shape[0], -1)
        rad = torch.clamp(torch.maximum(q - self.hi, self.lo - q), min=0)
        share = torch.zeros(B, num_agents, dtype=rad.dtype).scatter_reduce(1, owner, rad / ((self.hi - self.lo) / 2), "amax")
        return share, torch.zeros(B, num_agents, dtype=rad.dtype).scatter_reduce(1, owner, rad, "amax")


def _team_summary(share: torch.Tensor, rad: torch.Tensor, hits: list[torch.Tensor]) -> dict:
    """One team's statistics from its [T, B, a] excess shares and radians (NaN: not a live agent-step)."""
    s, r = share.flatten(), rad.flatten()
    keep = ~torch.isnan(s)
    s, deg = s[keep], torch.rad2deg(r[keep])
    h = torch.cat(hits) if hits else torch.zeros(0, dtype=torch.float64)
    return {"agent_steps": int(s.numel()),
            "excess_deg_p50": _quantile(deg, 0.5), "excess_deg_p99": _quantile(deg, 0.99),
            "excess_deg_max": float(deg.max()) if deg.numel() else 0.0,
            "excess_share_p99": _quantile(s, 0.99), "excess_share_max": float(s.max()) if s.numel() else 0.0,
            "past_5pct": float((s > 0.05).double().mean()) if s.numel() else 0.0,
            "past_10pct": float((s > 0.10).double().mean()) if s.numel() else 0.0,
            "hit_speed_p50": _quantile(h, 0.5), "hit_speed_p99": _quantile(h, 0.99)}


def limit_excess(env, steps: int = 300, act: Optional[Act] = None, seed: int = 0, penetration_every: int = 50) -> dict:
    """Play `steps` control steps of `env` (finished worlds respawn, as in training) and measure how
    far joints pass their limits (module docstring). Returns {"ants": {...}, "bugs": {...},
    "physics_resets", "env_steps_per_s"}."""
    if not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    if env.cfg.physics.backend != "c":
        raise ValueError(f"limit_excess reads every physics substep, which only physics.backend=c keeps; "
                         f"got physics.backend={env.cfg.physics.backend!r}")
    act = act or random_actions(env, seed)
    joints = _Joints.of(env)
    B = env.num_envs
    excess_share, excess_rad, hits = [], [], {t: [] for t in TEAMS}
    deepest = 0.0
    data = mujoco.MjData(env.world.model)
    resets0 = env.physics_resets_total
    td = env.reset()
    start = time.perf_counter()
    for t in range(steps):
        td = act(td)
        before = env.alive.clone()
        q_before = env.sim.state_t[:, joints.qpos].clone()
        td, _ = env.step_and_maybe_reset(td)
        td = env.step_mdp(td)
        for team, speed in joints.hit_speeds(env, q_before, before).items():
            hits[team].append(speed)
        # The control step's end state; an agent eliminated in it is parked, so only agents in play after it count.
        worst, worst_rad = joints.worst_excess(env.sim.state_t[:, joints.qpos], env.num_agents)
        live = before & env.alive & ~td.get("physics_reset", torch.zeros(B, 1, dtype=torch.bool)).reshape(B, 1)
        excess_share.append(torch.where(live, worst, math.nan))
        excess_rad.append(torch.where(live, worst_rad, math.nan))
        if penetration_every and t % penetration_every == 0:
            deepest = max(deepest, deepest_penetration(env, data))
    rate = steps * B / (time.perf_counter() - start)
    share, rad = torch.stack(excess_share), torch.stack(excess_rad)  # [T, B, A]
    out: dict = {"physics_resets": env.physics_resets_total - resets0, "env_steps_per_s": rate,
                 "deepest_penetration_mm": 1000.0 * deepest}
    for i, team in enumerate(TEAMS):
        mine = joints.agent_team == i
        out[team] = _team_summary(share[..., mine], rad[..., mine], hits[team])
    return out


def format_excess(result: dict) -> list[str]:
    """One line per team of `limit_excess`'s result."""
    lines = []
    for team in TEAMS:
        r = result[team]
        lines.append(f"  {team}: past the limit p50 {r['excess_deg_p50']:.2f} / p99 {r['excess_deg_p99']:.2f} / "
                     f"max {r['excess_deg_max']:.2f} deg (max {100 * r['excess_share_max']:.1f}% of the half-range); "
                     f"agent-steps past 5%: {100 * r['past_5pct']:.2f}%, past 10%: {100 * r['past_10pct']:.2f}%; "
                     f"hit speed p50 {r['hit_speed_p50']:.1f} / p99 {r['hit_speed_p99']:.1f} rad/s")
    return lines


__all__ = ["deepest_penetration", "limit_excess", "random_actions", "format_excess"]
