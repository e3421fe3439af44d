"""The arena's settings, piece by piece: physics, ring rules and rewards (eama.envs.config composes
them with the agent bodies into an EnvConfig; eama.envs.profiles gives each piece its values).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

TEAMS = ("ants", "bugs")
REWARD_PRESETS = ("stage1", "stage2", "composite")  # the preset names every profile defines
TIMEOUTS = ("terminated", "truncated")
# How stiff the joints' limits are (the solref of every hinge limit): "mujoco", as the MJCF compiles
# (MuJoCo's default time constant 0.02 s, damping ratio 1); "stiff", 2 x physics.timestep, the
# stiffest MuJoCo integrates stably (its own floor). docs/environment.md measures both.
JOINT_LIMITS = ("mujoco", "stiff")
# Which engine steps the worlds: "c", MuJoCo's C library on the CPU (mujoco.rollout); "warp", MuJoCo
# Warp on the env's device (float32; eama.envs.warp_sim, docs/environment.md "GPU backend").
BACKENDS = ("c", "warp")
# Speed only, never a different game: nthread (each world steps alone, bit for bit) and backend (the
# same model and rules in another engine; float32 moves trajectories by ~1e-6 at first, as two
# floating-point implementations do): a checkpoint plays in the other's arena as its own.
ARENA_IGNORED = frozenset({"physics.nthread", "physics.backend"})


@dataclass
class PhysicsConfig:
    timestep: float = 1.0 / 240.0  # MuJoCo step [s]
    substeps: int = 4  # physics steps per control step: 240 Hz / 4 = 60 Hz control
    integrator: str = "implicitfast"  # stable with stiff position servos, as cheap as Euler
    nthread: int = 2  # C threads stepping the batch (mujoco.rollout)
    max_qvel: float = 200.0  # any |qvel| above this counts as a physics divergence
    joint_limits: str = "mujoco"  # one of JOINT_LIMITS: how stiff the joints' limits are
    backend: str = "c"  # one of BACKENDS: the engine that steps the worlds (c on the CPU, warp on the env's device)


@dataclass
class ArenaConfig:
    radius: float = 4.5  # initial ring radius R0 [m]
    episode_steps: int = 1000  # T: R(t) = R0 (1 - t / T) [control steps]
    spawn_margin: tuple[float, float] = (0.25, 1.25)  # spawn radius R(1) - U(lo, hi): near the border, inside the ring at t=1
    spawn_per_axis: bool = False  # draw the margin per axis (x = r_x cos a, y = r_y sin a), as the public reset does
    dof_velocity_scale: float = 0.2  # joint velocities are observed x this
    joint_limit_tolerance: float = 0.01  # |scaled joint pos| >= 1 - tol counts as "at its limit"
    end_early: int = 0  # time runs out at step T - end_early (the public code ends at T - 1)
    timeout: str = "terminated"  # what running out of time is: "terminated" (game over) or "truncated" (bootstrap)
    eliminate_at_end: bool = False  # the ring still eliminates on the last step (else survivors share rank 1)

    def ring_radius(self, t):
        """R(t) = R0 (1 - t / T) for a step count t (a number, or a float tensor)."""
        return self.radius * (1.0 - t / self.episode_steps)

    @property
    def last_step(self) -> int:
        """The step at which time runs out."""
        return self.episode_steps - self.end_early


@dataclass
class RewardConfig:
    """One team's reward: the terms' default scales (eama.envs.rewards.reward_term), a preset of the
    arena's profile (its term scales and rank parameters), then overrides. A scale of 0 switches a
    term off (it is then not computed)."""

    preset: str = "composite"  # one of REWARD_PRESETS, as the profile defines it
    scales: dict[str, float] = field(default_factory=dict)  # per-term overrides of the preset
    r_win: Optional[float] = None  # rank reward scale (None: the preset's)
    rank_spread: Optional[float] = None  # rank reward step = spread * r_win / agents (None: the preset's)

    def resolve(self, preset) -> tuple[dict[str, float], float, float]:
        """(scales of the terms that are on, r_win, rank_spread) on top of `preset` (a RewardPreset)."""
        from eama.envs.rewards import TERMS, default_scales

        unknown = set(self.scales) - set(TERMS)
        if unknown:
            raise ValueError(f"unknown reward term(s) {sorted(unknown)}; expected some of {sorted(TERMS)}")
        # The preset's terms first (their order is the summation order), then terms on by their own default scale.
        merged = {k: float(v) for k, v in {**preset.scales, **{k: v for k, v in default_scales().items()
                                                              if k not in preset.scales}, **self.scales}.items()}
        r_win = preset.r_win if self.r_win is None else self.r_win
        spread = preset.rank_spread if self.rank_spread is None else self.rank_spread
        bad = {k: v for k, v in {**merged, "r_win": r_win, "rank_spread": spread}.items()
               if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)}
        if bad:
            raise ValueError(f"reward scales, r_win and rank_spread must be finite numbers, got {bad}")
        return {k: v for k, v in merged.items() if v != 0}, float(r_win), float(spread)
