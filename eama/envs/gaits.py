"""Open-loop alternating gaits (ant: diagonal trot, bug: tripod), steerable by heading.

Each leg k sits at angle theta_k in the torso frame, with a vertical-axis hip and an ankle that
bends the foot down. Legs alternate in two groups (even k / odd k: diagonal pairs for the
ant, tripods for the bug). In stance a hip sweeps the foot backwards along the wanted heading
phi (a hip turn delta moves the foot by delta * (-sin theta, cos theta), so its component along
phi is -delta sin(theta - phi)); in swing the ankle lifts the foot and the hip swings it back.
Targets are joint positions within what the servo can command (the joint range, cut to the
servo's target range); `to_action` maps them to the env's [-1, 1] actions (the inverse of the
env's ctrl = lo + (a + 1) / 2 (hi - lo) over the servo's target range). Which end of an ankle's
range lowers the foot is read from the model (the authors' bodies mirror some ankles' ranges).

`ChasePolicy` is the scripted policy used by `describe` (balance contests) and `render`:
every living agent walks towards the nearest living opponent. It reads the true simulator
state (privileged, for scripting only), not the observation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

DEFAULT_FREQ = 2.0  # gait cycles per second
DEFAULT_HIP_AMP = 1.0  # fraction of the half hip range swept per cycle
DEFAULT_LIFT = 0.6  # fraction of the ankle range the foot is lifted by in swing
# Per agent type (team name): the settings of each type's fastest direction-holding gait on the
# grid measured by `python -m eama.describe` (the 4-leg trot slips backwards above ~1.5 Hz).
GAIT_PARAMS = {"ants": {"freq": 1.0, "lift": 0.3}, "bugs": {"freq": 3.0, "lift": 0.6}}
STANCE = 0.15  # stance ankle target: this fraction of the ankle range below its upper limit


@dataclass(frozen=True)
class LegLayout:
    """Per-agent leg geometry for the gait (numpy, one row per leg)."""

    angle: np.ndarray  # [L] leg direction in the torso frame [rad]
    hip: np.ndarray  # [L] position in the agent's joint vector of each hip
    ankle: np.ndarray  # [L] ... and of each ankle
    lo: np.ndarray  # [nj] lowest commandable target: joint lower limit (or the servo's, if higher)
    hi: np.ndarray  # [nj] highest commandable target
    down: np.ndarray  # [L] +1 if raising the ankle angle lowers the foot, -1 if lowering it does
    ctrl_lo: np.ndarray  # [nj] the target that action -1 gives
    ctrl_hi: np.ndarray  # [nj] the target that action +1 gives

    @property
    def group(self) -> np.ndarray:
        return np.arange(len(self.angle)) % 2  # alternating groups: diagonal pairs / tripods


def leg_layout(model: mujoco.MjModel, prefix: str, joint_range: np.ndarray,
               ctrl_range: np.ndarray | None = None) -> LegLayout:
    """Read leg angles from the compiled model (the hip body's offset from the torso) and, per
    ankle, the sign of the rotation that lowers the foot (axis x foot direction, at rest)."""
    ctrl_range = joint_range if ctrl_range is None else ctrl_range
    angles, hips, ankles, down = [], [], [], []
    nleg = len(joint_range) // 2
    for k in range(nleg):
        hip = model.joint(f"{prefix}hip_{k}")
        body = model.jnt_bodyid[hip.id]
        # The hip joint's body sits at the end of the torso-fixed first segment.
        offset = model.body_pos[body]
        angles.append(math.atan2(offset[1], offset[0]))
        hips.append(2 * k)
        ankles.append(2 * k + 1)
        ankle = model.joint(f"{prefix}ankle_{k}")
        foot = model.jnt_bodyid[ankle.id]
        geom = int(np.flatnonzero(model.geom_bodyid == foot)[0])
        lift = np.cross(model.jnt_axis[ankle.id], model.geom_pos[geom])[2]  # d(foot z)/d(angle)
        down.append(1.0 if lift < 0 else -1.0)
    lo = np.maximum(joint_range[:, 0], ctrl_range[:, 0])
    hi = np.minimum(joint_range[:, 1], ctrl_range[:, 1])
    return LegLayout(angle=np.array(angles), hip=np.array(hips), ankle=np.array(ankles), lo=lo, hi=hi,
                     down=np.array(down), ctrl_lo=ctrl_range[:, 0].copy(), ctrl_hi=ctrl_range[:, 1].copy())


def _ankle_ends(layout: LegLayout) -> tuple[np.ndarray, np.ndarray]:
    """(foot-down end, foot-up end) of each ankle's commandable range."""
    lo, hi = layout.lo[layout.ankle], layout.hi[layout.ankle]
    return np.where(layout.down > 0, hi, lo), np.where(layout.down > 0, lo, hi)


def gait_targets(layout: LegLayout, t: np.ndarray, heading: np.ndarray, freq: float = DEFAULT_FREQ,
                 hip_amp: float = DEFAULT_HIP_AMP, lift: float = DEFAULT_LIFT,
                 active: np.ndarray | None = None) -> np.ndarray:
    """Joint position targets [B, nj] at times t [B] for body-frame headings [B] (radians).

    `active` [B] bool: False gives the neutral standing pose (mid range hips, ankles extended).
    """
    t = np.asarray(t, dtype=np.float64).reshape(-1, 1)
    heading = np.asarray(heading, dtype=np.float64).reshape(-1, 1)
    phase = 2 * math.pi * freq * t + math.pi * layout.group[None, :]  # [B, L]
    hip_mid = 0.5 * (layout.lo[layout.hip] + layout.hi[layout.hip])
    hip_half = 0.5 * (layout.hi[layout.hip] - layout.lo[layout.hip])
    a_down, a_up = _ankle_ends(layout)
    # Stance (phase in (0, pi)): -cos(phase) rises, so the hip turns in the sign of sin(theta - phi).
    sweep = np.sin(layout.angle[None, :] - heading) * -np.cos(phase)
    hip = hip_mid + hip_amp * hip_half * sweep
    swing = np.maximum(0.0, -np.sin(phase))  # 0 in stance, up to 1 mid-swing
    ankle = a_down - STANCE * (a_down - a_up) - lift * (a_down - a_up) * swing  # stand tall, lift in swing
    nj = len(layout.lo)
    out = np.empty((t.shape[0], nj))
    out[:, layout.hip] = hip
    out[:, layout.ankle] = ankle
    if active is not None:
        stand = standing_pose(layout)
        out = np.where(np.asarray(active).reshape(-1, 1), out, stand[None, :])
    return np.clip(out, layout.lo, layout.hi)


def standing_pose(layout: LegLayout) -> np.ndarray:
    """Hips centred, ankles extended like the gait's stance: the pose used for push tests."""
    pose = 0.5 * (layout.lo + layout.hi)
    a_down, a_up = _ankle_ends(layout)
    pose[layout.ankle] = a_down - STANCE * (a_down - a_up)
    return pose


def to_action(targets: np.ndarray, layout: LegLayout) -> np.ndarray:
    """Joint targets -> env actions in [-1, 1] (inverse of ctrl = lo + (a + 1) / 2 (hi - lo) over
    the servo's target range)."""
    return np.clip(2.0 * (targets - layout.ctrl_lo) / (layout.ctrl_hi - layout.ctrl_lo) - 1.0, -1.0, 1.0)


def yaw_of(quat: np.ndarray) -> np.ndarray:
    """Yaw [rad] of w-first quaternions [..., 4]."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


STRATEGIES = ("chase", "hold")


class ChasePolicy:
    """Scripted `td -> td` policy. Per team, a strategy:
    - "chase": each living agent walks at the nearest living opponent;
    - "hold": the team packs the centre: agent i walks to its own spot on a small circle round
      the origin (radius `hold_radius`, equal angles) and stands braced once within 0.15 m of it.

    Works with any `SumoEnv` (reads `env.sim.state_t`, `env.alive`, `env.step_count`), so it can
    stand in wherever a trained policy will go (render, evaluation).
    """

    def __init__(self, env, params: dict | None = None, strategies: dict | None = None,
                 hold_radius: float = 0.5) -> None:
        self.env = env
        world = env.world
        self.strategies = {"ants": "chase", "bugs": "chase", **(strategies or {})}
        for team, name in self.strategies.items():
            if name not in STRATEGIES:
                raise ValueError(f"unknown strategy {name!r} for {team}; expected one of {STRATEGIES}")
        sizes = {t: sum(a.team == t for a in world.agents) for t in ("ants", "bugs")}
        self.spots = np.array([[hold_radius * math.cos(2 * math.pi * a.index / sizes[a.team]),
                                hold_radius * math.sin(2 * math.pi * a.index / sizes[a.team])]
                               if sizes[a.team] > 1 else [0.0, 0.0] for a in world.agents])
        self.params = {t: dict(GAIT_PARAMS[t], **((params or {}).get(t, {}))) for t in GAIT_PARAMS}
        prefix = {"ants": "ant", "bugs": "bug"}
        self.layouts = [leg_layout(world.model, f"{prefix[a.team]}{a.index}/", a.joint_range, a.action_range)
                        for a in world.agents]
        qo = world.qpos_offset
        self.pos_idx = np.stack([qo + a.qpos[:3] for a in world.agents])
        self.quat_idx = np.stack([qo + a.qpos[3:7] for a in world.agents])
        self.teams = [a.team for a in world.agents]
        self.dt = env.cfg.physics.timestep * env.cfg.physics.substeps

    def targets(self) -> list[np.ndarray]:
        """Per agent [B, nj] joint targets for the current state."""
        # numpy on the host: a scripted helper, not the training path (one copy per step on a device)
        state = self.env.sim.state_t.cpu().numpy()
        alive = self.env.alive.cpu().numpy()
        xy = state[:, self.pos_idx[:, :2]]  # [B, A, 2]
        yaw = yaw_of(state[:, self.quat_idx])  # [B, A]
        t = self.env.step_count.cpu().numpy() * self.dt
        teams = np.array(self.teams)
        out = []
        for g, layout in enumerate(self.layouts):  # scripted helper: a loop over agents is fine here
            opp = (teams != teams[g])[None, :] & alive
            d = xy - xy[:, g:g + 1]
            dist = np.where(opp, np.linalg.norm(d, axis=-1), np.inf)
            j = dist.argmin(1)
            target = d[np.arange(len(j)), j]
            has_target = np.isfinite(dist.min(1))
            if self.strategies[self.teams[g]] == "hold":
                target = self.spots[g][None, :] - xy[:, g]
                has_target = np.linalg.norm(target, axis=-1) > 0.15  # close enough: stand braced
            heading_world = np.arctan2(target[:, 1], target[:, 0])
            out.append(gait_targets(layout, t, heading_world - yaw[:, g], active=has_target,
                                    **self.params[self.teams[g]]))
        return out

    def __call__(self, td):
        targets = self.targets()
        env = self.env
        for team in ("ants", "bugs"):
            acts = [to_action(targets[g], self.layouts[g]) for g, a in enumerate(env.world.agents) if a.team == team]
            td[team, "action"] = torch.as_tensor(np.stack(acts, 1), dtype=torch.float32, device=env.device)
        return td
