"""Named arena profiles: the same arena code, two sets of data.

- "authors" (default): the task the paper's authors trained on, read from their public IsaacGym
  code (GitHub 137wljs/TimeChamber, task MA_Ant_Bug_Battle; commits 320f700 for the curriculum
  task files and the bodies, 4a30d82 for the composite-reward task file). Its effective behaviour,
  not its defects: terms it computes but never adds are left out.
- "paper": the paper's text (Sections 4-5, appendices A.2, A.3, A.7), with eama's own bodies
  tuned by hand (docs/agents.md).

Every point where the two differ is a row of the table in docs/environment.md, with its sources.
A profile is data: bodies and actuation (`AgentConfig`), physics, ring and episode rules
(`ArenaConfig`), and the reward presets (term scales, rank reward parameters).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

from eama.envs.agents import AgentConfig
from eama.envs.config import REWARD_PRESETS, ArenaConfig, PhysicsConfig


@dataclass(frozen=True)
class RewardPreset:
    """A reward preset: term -> scale, and the rank reward's r_win - (k - 1) spread r_win / N."""

    scales: dict[str, float]
    r_win: float = 1000.0
    rank_spread: float = 1.0


@dataclass(frozen=True)
class Profile:
    name: str
    summary: str
    ant: Callable[[], AgentConfig]
    bug: Callable[[], AgentConfig]
    physics: Callable[[], PhysicsConfig]
    arena: Callable[[], ArenaConfig]
    rewards: dict[str, RewardPreset] = field(default_factory=dict)

    def make(self, part: str):
        """A fresh copy of one part: "ant", "bug", "physics" or "arena"."""
        return getattr(self, part)()

    def reward(self, preset: str) -> RewardPreset:
        if preset not in self.rewards:
            raise ValueError(f"unknown reward preset {preset!r}; expected one of {list(REWARD_PRESETS)}")
        return self.rewards[preset]


# ------------------------------------------------------------------------------------ paper
def _paper_ant() -> AgentConfig:
    # Light (density 5 on the nv_ant geometry: 0.91 kg), stiff fast servos but a low torque cap.
    return AgentConfig(xml="ant.xml", kp=40.0, kv=1.0, max_torque=6.0, density=5.0,
                       spawn_height=0.75, termination_height=0.31)


def _paper_bug() -> AgentConfig:
    # Bulky (RoboSumo bug x1.15, density 6: 1.78 kg) with a high torque cap but soft, well-damped
    # servos: strong and slow. kp is the balance knob: at kp 40 one bug also beat three scripted
    # ants (0/16 ant wins); at kp 20 three ants win 16/16 and one ant still loses 16/16.
    return AgentConfig(xml="bug.xml", kp=20.0, kv=3.0, max_torque=15.0, density=6.0,
                       spawn_height=0.6, termination_height=0.31)


PAPER = Profile(
    name="paper",
    summary="the paper's text; eama's hand-tuned bodies (capped servos), 1/240 s x 4, game over at T",
    ant=_paper_ant, bug=_paper_bug, physics=PhysicsConfig, arena=ArenaConfig,
    rewards={
        # Curriculum stage I (A.3): alpha_c1 (|p_{t-1}| - |p_t|)
        "stage1": RewardPreset({"center_progress": 10.0}),
        # Curriculum stage II (A.3): max(0, alpha_c2 v_target . v_dir), target = first alive opponent
        "stage2": RewardPreset({"chase": 10.0}),
        # Non-curriculum composite (A.2) with the paper's coefficients and the sparse rank reward
        "composite": RewardPreset({"center": 20.0, "joint_limit": -0.1, "torque": -0.0025, "motion": -1.0,
                                   "flip": -10.0, "rank": 1.0}, r_win=1000.0, rank_spread=1.0),
    },
)


# ------------------------------------------------------------------------------------ authors
def _authors_agent(xml: str, density: float) -> AgentConfig:
    # Both teams: IsaacGym DOF position drive, stiffness 85 and damping 2 from the task yaml; the
    # target is the action itself in radians (actionScale is read but unused); nothing in the task
    # sets the DOF effort, and IsaacGym's MJCF loader does not take it from the motor gear
    # (docs/environment.md), so the servo force is unbounded. The drive's damping replaces the
    # MJCF joint damping. Reset: joints at 0 clamped to their limits + U(-0.2, 0.2), joint
    # velocities U(-0.1, 0.1), torso at z = 1.0.
    return AgentConfig(xml=xml, kp=85.0, kv=2.0, max_torque=math.inf, density=density, spawn_height=1.0,
                       termination_height=0.31, joint_noise=0.2, target="radians", neutral="zero",
                       joint_vel_noise=0.1, joint_damping=0.0)


def _authors_physics() -> PhysicsConfig:
    # The task steps 1/60 s with 2 substeps (1/120 s physics, 60 Hz control). MuJoCo with these
    # unbounded servos is not stable enough at 1/120 s (contacts softened to 2 dt: 167 mm deepest
    # penetration under random actions, against 55 mm at 1/240 s; scripts/physics_stability.py,
    # docs/environment.md), so this profile keeps 1/240 s x 4: the same 60 Hz control.
    return PhysicsConfig(timestep=1.0 / 240.0, substeps=4)


def _authors_arena() -> ArenaConfig:
    radius, T = 4.5, 1000
    # Public reset: per-axis radii (R0 - 1) - U(0, 1), i.e. R(1) - U(1 - R0/T, 2 - R0/T).
    # The episode ends at step T - 1 (progress >= episodeLength - 1), where the ring (R = R0/T)
    # still eliminates; rl_games bootstraps the value at that timeout (value_bootstrap: True).
    return ArenaConfig(radius=radius, episode_steps=T, spawn_margin=(1.0 - radius / T, 2.0 - radius / T),
                       spawn_per_axis=True, end_early=1, timeout="truncated", eliminate_at_end=True)


AUTHORS = Profile(
    name="authors",
    summary="the authors' public IsaacGym task: its bodies, PD servos (kp 85, kd 2), bootstrapped timeout",
    ant=lambda: _authors_agent("ant_authors.xml", 5.0), bug=lambda: _authors_agent("bug_authors.xml", 2.34),
    physics=_authors_physics, arena=_authors_arena,
    rewards={
        # Stage-1 task file (320f700): -move_scale * (|p_t|^2 - |p_{t-1}|^2), move_scale 10; all else 0.
        "stage1": RewardPreset({"center_progress_sq": 10.0}),
        # Stage-2 task file (320f700): max(0, v_target . v_dir) x 10 towards the first alive opponent.
        "stage2": RewardPreset({"chase": 10.0}),
        # Composite task file (4a30d82): 0.2 exp(-|p|), -0.000025 |tau|^2, + exp(-|tau|_1) (added, not
        # subtracted), joints at their upper limit x -0.1, and 2000 - (k - 1) 4000 / N at the end.
        "composite": RewardPreset({"center": 0.2, "torque": -0.000025, "motion": 1.0, "joint_upper_limit": -0.1,
                                   "rank": 1.0}, r_win=2000.0, rank_spread=2.0),
    },
)

PROFILES: dict[str, Profile] = {p.name: p for p in (AUTHORS, PAPER)}
DEFAULT_PROFILE = "authors"


def get_profile(name: str) -> Profile:
    if name not in PROFILES:
        raise ValueError(f"unknown arena profile {name!r}; expected one of {list(PROFILES)}")
    return PROFILES[name]
