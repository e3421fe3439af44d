"""Configuration of the sumo arena: agent bodies, physics, ring rules and rewards.

An arena is one of the named profiles of `eama.envs.profiles` ("authors": the task the paper's
authors ran, from their public code, the default; "paper": the paper's text), then any overrides:
`make_env(..., profile="paper", **overrides)` reaches every field (see `EnvConfig.from_overrides`).
Every value is justified in docs/environment.md.
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Optional

from eama.envs.agents import AgentConfig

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


@dataclass
class EnvConfig:
    """The arena: `profile` (as it was in `revision`) supplies every field left None; explicit fields win."""

    num_ants: int = 2
    num_bugs: int = 1
    profile: str = "authors"  # one of eama.envs.profiles.PROFILES
    revision: Optional[int] = None  # the profile's revision (None: its latest; set to the number on construction)
    ant: Optional[AgentConfig] = None
    bug: Optional[AgentConfig] = None
    physics: Optional[PhysicsConfig] = None
    arena: Optional[ArenaConfig] = None
    ants_reward: Optional[RewardConfig] = None
    bugs_reward: Optional[RewardConfig] = None

    def __post_init__(self) -> None:
        from eama.envs.profiles import get_profile

        prof = get_profile(self.profile)
        self.revision = prof.check_revision(self.revision)
        for name in ("ant", "bug", "physics", "arena"):
            if getattr(self, name) is None:
                setattr(self, name, prof.make(name, self.revision))
        for team in TEAMS:
            if getattr(self, f"{team}_reward") is None:
                setattr(self, f"{team}_reward", RewardConfig(preset="composite"))
        self.validate()

    def validate(self) -> "EnvConfig":
        for name in ("num_ants", "num_bugs"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        self.ant.validate("ant")
        self.bug.validate("bug")
        p, a = self.physics, self.arena
        for name, value in (("physics.substeps", p.substeps), ("physics.nthread", p.nthread),
                            ("arena.episode_steps", a.episode_steps)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        for name, value in (("physics.timestep", p.timestep), ("physics.max_qvel", p.max_qvel),
                            ("arena.radius", a.radius), ("arena.dof_velocity_scale", a.dof_velocity_scale)):
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if p.joint_limits not in JOINT_LIMITS:
            raise ValueError(f"physics.joint_limits must be one of {JOINT_LIMITS}, got {p.joint_limits!r}")
        if p.backend not in BACKENDS:
            raise ValueError(f"physics.backend must be one of {BACKENDS}, got {p.backend!r}")
        if not 0 <= a.joint_limit_tolerance < 1:
            raise ValueError(f"arena.joint_limit_tolerance must be in [0, 1), got {a.joint_limit_tolerance!r}")
        if isinstance(a.end_early, bool) or not isinstance(a.end_early, int) or not 0 <= a.end_early < a.episode_steps:
            raise ValueError(f"arena.end_early must be an integer in [0, episode_steps = {a.episode_steps}), "
                             f"got {a.end_early!r}")
        if a.timeout not in TIMEOUTS:
            raise ValueError(f"arena.timeout must be one of {TIMEOUTS}, got {a.timeout!r}")
        r1 = a.ring_radius(1)  # the ring after the first step
        margin = tuple(a.spawn_margin)
        if len(margin) != 2 or not 0 <= margin[0] <= margin[1] < r1:
            raise ValueError(f"arena.spawn_margin must be (lo, hi) with 0 <= lo <= hi < R(1) = {r1:.3f} m "
                             f"(spawn radius R(1) - U(lo, hi)), got {tuple(a.spawn_margin)!r}")
        for team in TEAMS:
            self.reward(team)
        return self

    @property
    def team_sizes(self) -> dict[str, int]:
        return {"ants": self.num_ants, "bugs": self.num_bugs}

    def agent_config(self, team: str) -> AgentConfig:
        return {"ants": self.ant, "bugs": self.bug}[team]

    def reward_config(self, team: str) -> RewardConfig:
        return {"ants": self.ants_reward, "bugs": self.bugs_reward}[team]

    def reward(self, team: str) -> tuple[dict[str, float], float, float]:
        """(term scales that are on, r_win, rank_spread) of `team`: its preset in this profile + overrides."""
        from eama.envs.profiles import get_profile

        rc = self.reward_config(team)
        return rc.resolve(get_profile(self.profile).reward(rc.preset))

    @classmethod
    def from_overrides(cls, scenario: str, profile: str = "authors", revision: Optional[int] = None,
                       **overrides) -> "EnvConfig":
        """Build from a scenario name, a profile (in `revision`, None: its latest) and overrides.

        Overrides are either whole fields (`arena=ArenaConfig(...)`), dotted paths written with
        double underscores or dots (`arena__radius=3.0`, `**{"physics.substeps": 2}`), or the
        shortcuts `ants_reward="stage2"` / `bugs_reward="composite"` (the profile's preset).
        """
        from eama.envs.profiles import get_profile

        get_profile(profile).check_revision(revision)  # an unknown profile or revision fails before anything else
        num_ants, num_bugs = parse_scenario(scenario)
        cfg = cls(num_ants=num_ants, num_bugs=num_bugs, profile=profile, revision=revision)
        paths = [(key.replace("__", ".").split("."), value, key) for key, value in overrides.items()]
        # A preset shortcut replaces the whole RewardConfig, so it goes first: per-term overrides of
        # the same team then apply on top of it whatever order they were written in.
        paths.sort(key=lambda item: not _is_preset_shortcut(item[0], item[1]))
        for path, value, key in paths:
            if path in (["profile"], ["revision"]):
                raise ValueError(f"the {path[0]} is make_env's own argument ({path[0]}={value!r}), not an override")
            if _is_preset_shortcut(path, value):
                value = RewardConfig(preset=value)
            _set_path(cfg, path, value, key)
        cfg.validate()
        return cfg


def _is_preset_shortcut(path: list[str], value) -> bool:
    """`ants_reward="stage2"`: a whole team reward given by its preset name."""
    return len(path) == 1 and path[0] in ("ants_reward", "bugs_reward") and isinstance(value, str)


_SCENARIO = re.compile(r"^(\d+)a(\d+)b$")


def parse_scenario(scenario: str) -> tuple[int, int]:
    """'3a2b' -> (3, 2). Any '{m}a{n}b' with m, n >= 1."""
    match = _SCENARIO.match(str(scenario))
    if match is None:
        raise ValueError(f"unknown scenario {scenario!r}; expected '{{m}}a{{n}}b' such as '2a1b', '3a1b', '3a2b'")
    m, n = int(match.group(1)), int(match.group(2))
    if m < 1 or n < 1:
        raise ValueError(f"scenario {scenario!r} needs at least 1 ant and 1 bug, got {m} ants and {n} bugs")
    return m, n


def _set_path(obj, path: list[str], value, original_key: str) -> None:
    for i, name in enumerate(path):
        if isinstance(obj, dict):
            if i == len(path) - 1:
                obj[name] = value
                return
            obj = obj.setdefault(name, {})
            continue
        names = [f.name for f in dataclasses.fields(obj)]
        if name not in names:
            raise ValueError(f"unknown env override {original_key!r}: {type(obj).__name__} has no field {name!r}; "
                             f"expected one of {names}")
        if i == len(path) - 1:
            setattr(obj, name, value)
            return
        obj = getattr(obj, name)
