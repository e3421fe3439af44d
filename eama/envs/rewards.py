"""Reward terms. A team's reward is sum_k scale_k * term_k; each term is reported on its own.

Every term maps a `TeamFrame` to a per-agent tensor [B, n] and is registered by name with its
default scale and its parameters beside it:

    @reward_term(scale=0.0, angle=math.pi / 6)   # scale 0: off unless a preset or an override sets one
    def upside_down(f: TeamFrame, angle: float) -> torch.Tensor: ...

A scale of zero switches a term off (it is then not computed). A team's scales are, in order:
the terms' own nonzero default scales, its preset's (presets are data: eama.envs.profiles), its
overrides (env.<team>_reward.scales.<term>, eama.envs.config.RewardConfig). Adding a term on the
quantities of `TeamFrame` is one function here (plus its test): it then appears in the env's
reward_terms and in the total wherever its scale is nonzero. The terms of the paper's appendix
A.2 (composite) and A.3 (curriculum stages) as written, and those of the authors' public task
code where it computes them otherwise (`center_progress_sq`, `joint_upper_limit`, `upside_down`);
the arena profiles (eama.envs.profiles) choose terms and scales. See docs/environment.md.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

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


@dataclass(frozen=True)
class RewardTerm:
    """A registered term: `term(frame)` is fn(frame, **params); `scale` its default (0: off)."""

    name: str
    fn: Callable[..., torch.Tensor]
    scale: float = 0.0
    params: dict[str, Any] = field(default_factory=dict)

    def __call__(self, frame: TeamFrame) -> torch.Tensor:
        return self.fn(frame, **self.params)


TERMS: dict[str, RewardTerm] = {}  # name -> term, in registration order


def reward_term(name: str | None = None, scale: float = 0.0, **params) -> Callable:
    """Register the decorated function as a reward term (its name by default) with its default
    scale and parameters; returns the function unchanged."""

    def add(fn: Callable[..., torch.Tensor]) -> Callable[..., torch.Tensor]:
        TERMS[name or fn.__name__] = RewardTerm(name or fn.__name__, fn, float(scale), dict(params))
        return fn

    return add


def unregister_term(name: str) -> None:
    """Remove a term (tests that register a toy term clean up with this)."""
    TERMS.pop(name, None)


def default_scales() -> dict[str, float]:
    """The terms' own nonzero default scales (on in every preset unless it or an override says otherwise)."""
    return {name: t.scale for name, t in TERMS.items() if t.scale != 0}


@reward_term()
def center_progress(f: TeamFrame) -> torch.Tensor:
    """Stage I: |p_{t-1}| - |p_t| (positive when moving towards the centre)."""
    return f.prev_xy.norm(dim=-1) - f.xy.norm(dim=-1)


@reward_term()
def center_progress_sq(f: TeamFrame) -> torch.Tensor:
    """Stage I of the public code (and Section 4.1.1's prose): |p_{t-1}|^2 - |p_t|^2."""
    return f.prev_xy.pow(2).sum(-1) - f.xy.pow(2).sum(-1)


@reward_term()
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


@reward_term()
def center(f: TeamFrame) -> torch.Tensor:
    """Composite centering bonus exp(-|p|)."""
    return torch.exp(-f.xy.norm(dim=-1))


@reward_term()
def joint_limit(f: TeamFrame) -> torch.Tensor:
    """Number of joints at their motion limits (|scaled pos| >= 1 - tolerance)."""
    return (f.joint_pos.abs() >= 1.0 - f.limit_tolerance).sum(-1).to(f.xy.dtype)


@reward_term()
def joint_upper_limit(f: TeamFrame) -> torch.Tensor:
    """Joints at their upper limit only (scaled pos > 1 - tolerance), as the public code counts them."""
    return (f.joint_pos > 1.0 - f.limit_tolerance).sum(-1).to(f.xy.dtype)


@reward_term()
def torque(f: TeamFrame) -> torch.Tensor:
    """Squared L2 norm of the applied torques."""
    return f.torque.pow(2).sum(-1)


@reward_term()
def motion(f: TeamFrame) -> torch.Tensor:
    """exp(-|tau|_1): close to 1 when the agent stands still (a penalty with a negative scale)."""
    return torch.exp(-f.torque.abs().sum(-1))


def yaw(quat: torch.Tensor) -> torch.Tensor:
    w, x, y, z = quat.unbind(-1)
    return torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@reward_term()
def flip(f: TeamFrame) -> torch.Tensor:
    """1(|yaw| < pi/4), implemented as the paper writes it (yaw, not roll or pitch)."""
    return (yaw(f.quat).abs() < math.pi / 4).to(f.xy.dtype)


UPSIDE_DOWN_ANGLE = math.pi / 6  # the public code's threshold (its latest task files; pi/4 before)


@reward_term(angle=UPSIDE_DOWN_ANGLE)
def upside_down(f: TeamFrame, angle: float = UPSIDE_DOWN_ANGLE) -> torch.Tensor:
    """The public code's "flip" as it evaluates: its yaw formula applied to IsaacGym's (x, y, z, w)
    quaternion read as (w, x, y, z), i.e. atan2(2 (x w + y z), 1 - 2 (z^2 + w^2)) in MuJoCo's
    terms, flagged when below pi/6 in magnitude. That is pi for an upright body at any heading
    and 0 upside down: it fires only for a torso tilted past 150 degrees."""
    w, x, y, z = f.quat.unbind(-1)
    yaw_ = torch.atan2(2.0 * (x * w + y * z), 1.0 - 2.0 * (z * z + w * w)).abs()
    return (yaw_ < angle).to(f.xy.dtype)


@reward_term()
def rank(f: TeamFrame) -> torch.Tensor:
    """Sparse outcome reward at the agent's own termination: r_win - (k - 1) spread r_win / agentNum
    (spread 1: the paper's A.2; spread 2: the public composite code, 2000 - (k - 1) 4000 / N)."""
    value = f.r_win - (f.rank.to(f.xy.dtype) - 1.0) * f.rank_spread * f.r_win / f.n_total
    return value * f.finished


def compute_terms(frame: TeamFrame, scales: dict[str, float]) -> dict[str, torch.Tensor]:
    """Scaled terms {name: [B, n]}; their sum is the team's reward."""
    return {name: scale * TERMS[name](frame) for name, scale in scales.items()}
