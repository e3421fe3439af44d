"""Configuration of the sumo arena: agent bodies, physics, ring rules and rewards.

Every field has a documented default; `make_env(..., **overrides)` reaches them all
(see `EnvConfig.from_overrides`). Defaults are justified in docs/environment.md.
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field

from eama.envs.agents import AgentConfig, default_ant, default_bug

TEAMS = ("ants", "bugs")


@dataclass
class PhysicsConfig:
    timestep: float = 1.0 / 240.0  # MuJoCo step [s]
    substeps: int = 4  # physics steps per control step: 240 Hz / 4 = 60 Hz control
    integrator: str = "implicitfast"  # stable with stiff position servos, as cheap as Euler
    nthread: int = 2  # C threads stepping the batch (mujoco.rollout)
    max_qvel: float = 200.0  # any |qvel| above this counts as a physics divergence


@dataclass
class ArenaConfig:
    radius: float = 4.5  # initial ring radius R0 [m]
    episode_steps: int = 1000  # T: R(t) = R0 (1 - t / T) [control steps]
    spawn_margin: tuple[float, float] = (0.25, 1.25)  # spawn radius R(1) - U(lo, hi): near the border, inside the ring at t=1
    dof_velocity_scale: float = 0.2  # joint velocities are observed x this
    joint_limit_tolerance: float = 0.01  # |scaled joint pos| >= 1 - tol counts as "at its limit"

    def ring_radius(self, t):
        """R(t) = R0 (1 - t / T) for a step count t (a number, or a float tensor)."""
        return self.radius * (1.0 - t / self.episode_steps)


# Reward presets: term -> scale. A scale of 0 switches a term off (it is then not computed).
REWARD_PRESETS: dict[str, dict[str, float]] = {
    # Curriculum stage I (A.3): alpha_c1 (|p_{t-1}| - |p_t|)
    "stage1": {"center_progress": 10.0},
    # Curriculum stage II (A.3): max(0, alpha_c2 v_target . v_dir), target = first alive opponent
    "stage2": {"chase": 10.0},
    # Non-curriculum composite (A.2) with the paper's coefficients and the sparse rank reward
    "composite": {"center": 20.0, "joint_limit": -0.1, "torque": -0.0025, "motion": -1.0,
                  "flip": -10.0, "rank": 1.0},
}


@dataclass
class RewardConfig:
    preset: str = "composite"  # one of REWARD_PRESETS
    scales: dict[str, float] = field(default_factory=dict)  # per-term overrides of the preset
    r_win: float = 1000.0  # sparse rank reward scale (A.2)

    def resolved_scales(self) -> dict[str, float]:
        if self.preset not in REWARD_PRESETS:
            raise ValueError(f"unknown reward preset {self.preset!r}; expected one of {sorted(REWARD_PRESETS)}")
        from eama.envs.rewards import TERMS

        unknown = set(self.scales) - set(TERMS)
        if unknown:
            raise ValueError(f"unknown reward term(s) {sorted(unknown)}; expected some of {sorted(TERMS)}")
        merged = {k: float(v) for k, v in {**REWARD_PRESETS[self.preset], **self.scales}.items()}
        bad = {k: v for k, v in merged.items() if not math.isfinite(v)}
        if bad or not math.isfinite(self.r_win):
            raise ValueError(f"reward scales and r_win must be finite numbers, got {bad or {'r_win': self.r_win}}")
        return {k: v for k, v in merged.items() if v != 0}


@dataclass
class EnvConfig:
    num_ants: int = 2
    num_bugs: int = 1
    ant: AgentConfig = field(default_factory=default_ant)
    bug: AgentConfig = field(default_factory=default_bug)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    arena: ArenaConfig = field(default_factory=ArenaConfig)
    ants_reward: RewardConfig = field(default_factory=RewardConfig)
    bugs_reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        for name in ("num_ants", "num_bugs"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        p, a = self.physics, self.arena
        for name, value in (("physics.substeps", p.substeps), ("physics.nthread", p.nthread),
                            ("arena.episode_steps", a.episode_steps)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        for name, value in (("physics.timestep", p.timestep), ("physics.max_qvel", p.max_qvel),
                            ("arena.radius", a.radius), ("arena.dof_velocity_scale", a.dof_velocity_scale)):
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not 0 <= a.joint_limit_tolerance < 1:
            raise ValueError(f"arena.joint_limit_tolerance must be in [0, 1), got {a.joint_limit_tolerance!r}")
        r1 = a.ring_radius(1)  # the ring after the first step
        margin = tuple(a.spawn_margin)
        if len(margin) != 2 or not 0 <= margin[0] <= margin[1] < r1:
            raise ValueError(f"arena.spawn_margin must be (lo, hi) with 0 <= lo <= hi < R(1) = {r1:.3f} m "
                             f"(spawn radius R(1) - U(lo, hi)), got {tuple(a.spawn_margin)!r}")

    @property
    def team_sizes(self) -> dict[str, int]:
        return {"ants": self.num_ants, "bugs": self.num_bugs}

    def agent_config(self, team: str) -> AgentConfig:
        return {"ants": self.ant, "bugs": self.bug}[team]

    def reward_config(self, team: str) -> RewardConfig:
        return {"ants": self.ants_reward, "bugs": self.bugs_reward}[team]

    @classmethod
    def from_overrides(cls, scenario: str, **overrides) -> "EnvConfig":
        """Build from a scenario name plus overrides.

        Overrides are either whole fields (`arena=ArenaConfig(...)`), dotted paths written with
        double underscores or dots (`arena__radius=3.0`, `**{"physics.substeps": 2}`), or the
        shortcuts `ants_reward="stage2"` / `bugs_reward="composite"` (a preset name).
        """
        num_ants, num_bugs = parse_scenario(scenario)
        cfg = cls(num_ants=num_ants, num_bugs=num_bugs)
        paths = [(key.replace("__", ".").split("."), value, key) for key, value in overrides.items()]
        # A preset shortcut replaces the whole RewardConfig, so it goes first: per-term overrides of
        # the same team then apply on top of it whatever order they were written in.
        paths.sort(key=lambda item: not _is_preset_shortcut(item[0], item[1]))
        for path, value, key in paths:
            if _is_preset_shortcut(path, value):
                value = RewardConfig(preset=value)
            _set_path(cfg, path, value, key)
        cfg.__post_init__()
        for team in TEAMS:
            cfg.reward_config(team).resolved_scales()  # validate early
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
