"""Reward terms. A team's reward is sum_k scale_k * term_k; each term is reported on its own.

Every term maps a `TeamFrame` to a per-agent tensor [B, n]. The terms of the paper's appendix
A.2 (composite) and A.3 (curriculum stages) as written, and those of the authors' public task
code where it computes them otherwise (`center_progress_sq`, `joint_upper_limit`, `upside_down`);
the arena profiles (eama.envs.profiles) choose terms and scales. See docs/environment.md.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import torch


@dataclass
class TeamFrame:
    """What the reward terms of one team see after a control step (all [B, n, ...])."""

    xy: torch.Tensor  # [B, n, 2] planar torso position now
    prev_xy: torch.Tensor  # [B, n, 2] at the previous control step
    quat: torch.Tensor  # [B, n, 4] torso orientation, w first
    joint_pos: torch.Tensor  # [B, n, nj] scaled to [-1, 1] by the joint limits
    torque: torch.Tensor  # [B, n, nj] actuator torque, averaged over the substeps
    opp_xy: torch.Tensor  # [B, n_opp, 2] opponents' planar positions now
    opp_alive: torch.Tensor  # [B, n_opp] bool, opponents in play at the start of this step
    rank: torch.Tensor  # [B, n] elimination rank (1 = best), 0 while undecided
    finished: torch.Tensor  # [B, n] bool: the agent's own termination happened at this step
    n_total: int  # agentNum: all agents of both teams
    r_win: float
    rank_spread: float  # rank reward step = rank_spread * r_win / n_total
    limit_tolerance: float


def center_progress(f: TeamFrame) -> torch.Tensor:
    """Stage I: |p_{t-1}| - |p_t| (positive when moving towards the centre)."""
    return f.prev_xy.norm(dim=-1) - f.xy.norm(dim=-1)


def center_progress_sq(f: TeamFrame) -> torch.Tensor:
    """Stage I of the public code (and Section 4.1.1's prose): |p_{t-1}|^2 - |p_t|^2."""
    return f.prev_xy.pow(2).sum(-1) - f.xy.pow(2).sum(-1)


def chase(f: TeamFrame) -> torch.Tensor:
    """Stage II: max(0, v_target . v_dir) towards the first alive opponent (index order).

    The scale alpha_c2 > 0 multiplies outside the max, which is the same thing.
    With no opponent alive the term is 0.
    """
    first = torch.argmax(f.opp_alive.to(torch.int8), dim=-1)  # first True; 0 when none
    target = torch.gather(f.opp_xy, 1, first[:, None, None].expand(-1, 1, 2))  # [B, 1, 2]
    v_target = target - f.prev_xy
    v_dir = f.xy - f.prev_xy
    value = (v_target * v_dir).sum(-1).clamp_min(0.0)
    return value * f.opp_alive.any(-1, keepdim=True)


def center(f: TeamFrame) -> torch.Tensor:
    """Composite centering bonus exp(-|p|)."""
    return torch.exp(-f.xy.norm(dim=-1))


def joint_limit(f: TeamFrame) -> torch.Tensor:
    """Number of joints at their motion limits (|scaled pos| >= 1 - tolerance)."""
    return (f.joint_pos.abs() >= 1.0 - f.limit_tolerance).sum(-1).to(f.xy.dtype)


def joint_upper_limit(f: TeamFrame) -> torch.Tensor:
    """Joints at their upper limit only (scaled pos > 1 - tolerance), as the public code counts them."""
    return (f.joint_pos > 1.0 - f.limit_tolerance).sum(-1).to(f.xy.dtype)


def torque(f: TeamFrame) -> torch.Tensor:
    """Squared L2 norm of the applied torques."""
    return f.torque.pow(2).sum(-1)


def motion(f: TeamFrame) -> torch.Tensor:
    """exp(-|tau|_1): close to 1 when the agent stands still (a penalty with a negative scale)."""
    return torch.exp(-f.torque.abs().sum(-1))


def yaw(quat: torch.Tensor) -> torch.Tensor:
    w, x, y, z = quat.unbind(-1)
    return torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def flip(f: TeamFrame) -> torch.Tensor:
    """1(|yaw| < pi/4), implemented as the paper writes it (yaw, not roll or pitch)."""
    return (yaw(f.quat).abs() < math.pi / 4).to(f.xy.dtype)


UPSIDE_DOWN_ANGLE = math.pi / 6  # the public code's threshold (its latest task files; pi/4 before)


def upside_down(f: TeamFrame) -> torch.Tensor:
    """The public code's "flip" as it evaluates: its yaw formula applied to IsaacGym's (x, y, z, w)
    quaternion read as (w, x, y, z), i.e. atan2(2 (x w + y z), 1 - 2 (z^2 + w^2)) in MuJoCo's
    terms, flagged when below pi/6 in magnitude. That is pi for an upright body at any heading
    and 0 upside down: it fires only for a torso tilted past 150 degrees."""
    w, x, y, z = f.quat.unbind(-1)
    angle = torch.atan2(2.0 * (x * w + y * z), 1.0 - 2.0 * (z * z + w * w))
    return (angle.abs() < UPSIDE_DOWN_ANGLE).to(f.xy.dtype)


def rank(f: TeamFrame) -> torch.Tensor:
    """Sparse outcome reward at the agent's own termination: r_win - (k - 1) spread r_win / agentNum
    (spread 1: the paper's A.2; spread 2: the public composite code, 2000 - (k - 1) 4000 / N)."""
    value = f.r_win - (f.rank.to(f.xy.dtype) - 1.0) * f.rank_spread * f.r_win / f.n_total
    return value * f.finished


TERMS: dict[str, Callable[[TeamFrame], torch.Tensor]] = {
    "center_progress": center_progress,
    "center_progress_sq": center_progress_sq,
    "chase": chase,
    "center": center,
    "joint_limit": joint_limit,
    "joint_upper_limit": joint_upper_limit,
    "torque": torque,
    "motion": motion,
    "flip": flip,
    "upside_down": upside_down,
    "rank": rank,
}


def compute_terms(frame: TeamFrame, scales: dict[str, float]) -> dict[str, torch.Tensor]:
    """Scaled terms {name: [B, n]}; their sum is the team's reward."""
    return {name: scale * TERMS[name](frame) for name, scale in scales.items()}
