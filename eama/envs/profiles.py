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

A profile has numbered revisions: its parts describe the latest, and each earlier revision is the
settings that rebuild it on top of the latest (`Revision.restore`), so a checkpoint trained in an
earlier arena still plays in its own (eama.storage.checkpoint records the revision).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable

from eama.envs.agents import AgentConfig
from eama.envs.settings import REWARD_PRESETS, ArenaConfig, PhysicsConfig


@dataclass(frozen=True)
class RewardPreset:
    """A reward preset: term -> scale, and the rank reward's r_win - (k - 1) spread r_win / N."""

    scales: dict[str, float]
    r_win: float = 1000.0
    rank_spread: float = 1.0


@dataclass(frozen=True)
class Revision:
    """One revision of a profile: what changed in it, and for an earlier one the settings
    {part: {field: value}} that rebuild it from the latest revision's parts."""

    number: int
    change: str
    restore: dict[str, dict[str, Any]] = field(default_factory=dict)


@dataclass(frozen=True)
class Profile:
    name: str
    summary: str
    ant: Callable[[], AgentConfig]
    bug: Callable[[], AgentConfig]
    physics: Callable[[], PhysicsConfig]
    arena: Callable[[], ArenaConfig]
    rewards: dict[str, RewardPreset] = field(default_factory=dict)
    revisions: tuple[Revision, ...] = (Revision(1, "first"),)  # oldest first; the last is what the parts build

    @property
    def revision(self) -> int:
        """The latest revision: what `make` builds with no revision asked for."""
        return self.revisions[-1].number

    def check_revision(self, revision: int | None) -> int:
        """`revision`, or the latest for None; ValueError naming the choices for an unknown one."""
        if revision is None:
            return self.revision
        numbers = [r.number for r in self.revisions]
        if isinstance(revision, bool) or not isinstance(revision, int) or revision not in numbers:
            raise ValueError(f"unknown arena revision {revision!r} of profile {self.name!r}; expected one of {numbers}")
        return revision

    def make(self, part: str, revision: int | None = None):
        """A fresh copy of one part ("ant", "bug", "physics" or "arena") as it was in `revision`
        (None: the latest)."""
        revision = self.check_revision(revision)
        value = getattr(self, part)()
        restore = next(r for r in self.revisions if r.number == revision).restore.get(part, {})
        return dataclasses.replace(value, **restore) if restore else value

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


def _paper_physics() -> PhysicsConfig:
    # 1/240 s x 4 (60 Hz control); joint limits at MuJoCo's stiffest stable time constant (2 x 1/240 s):
    # at its default 0.02 s trained ants bent a joint 16% of its half-range past a limit
    # (docs/environment.md, the limits row).
    return PhysicsConfig(joint_limits="stiff")


PAPER = Profile(
    name="paper",
    summary="the paper's text; eama's hand-tuned bodies (capped servos), 1/240 s x 4, game over at T",
    ant=_paper_ant, bug=_paper_bug, physics=_paper_physics, arena=ArenaConfig,
    revisions=(Revision(1, "the arena of eama's versions before revisions, bit for bit: MuJoCo's default soft "
                           "joint limits (time constant 0.02 s)", restore={"physics": {"joint_limits": "mujoco"}}),
               Revision(2, "joint limits at MuJoCo's stiffest stable time constant, 2 x timestep")),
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
    # PhysX holds an articulation's joint limit as a hard constraint: a target past the limit rests
    # the joint on it. MuJoCo's limits are soft, so the target is saturated at the joint's range
    # (statically what the hard limit does) and the limit made as stiff as MuJoCo allows (physics).
    return AgentConfig(xml=xml, kp=85.0, kv=2.0, max_torque=math.inf, density=density, spawn_height=1.0,
                       termination_height=0.31, joint_noise=0.2, target="radians_saturated", neutral="zero",
                       joint_vel_noise=0.1, joint_damping=0.0)


def _authors_physics() -> PhysicsConfig:
    # The task steps 1/60 s with 2 substeps (1/120 s physics, 60 Hz control). In MuJoCo a joint
    # limit's stiffest time constant is 2 x timestep, and the joint overshoots it by about its speed
    # at impact x that: at 1/120 s (and 1/240 s) the bugs' hips still pass 5% of their half-range
    # in 36% (2.5%) of random agent-steps. 1/600 s x 10 (the same 60 Hz control) holds every joint
    # within 5% in > 99.9% of agent-steps, random or trained (experiments/scripts/limit_study.py, docs/environment.md).
    return PhysicsConfig(timestep=1.0 / 600.0, substeps=10, joint_limits="stiff")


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
    revisions=(Revision(1, "soft joint limits: targets in radians past the joints' ranges bend them (MuJoCo's "
                           "default limit time constant 0.02 s, 1/240 s x 4); the 2a1b and 3a2b campaigns of 2026-12",
                        restore={"ant": {"target": "radians"}, "bug": {"target": "radians"},
                                 "physics": {"timestep": 1.0 / 240.0, "substeps": 4, "joint_limits": "mujoco"}}),
               Revision(2, "joints that hold their limits: targets saturated at the joints' ranges, limits at "
                           "MuJoCo's stiffest (2 x timestep), 1/600 s x 10")),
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
