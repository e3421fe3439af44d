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
from dataclasses import dataclass
from typing import Optional

from eama.envs.agents import AgentConfig
from eama.envs.profiles import get_profile
from eama.envs.settings import BACKENDS, JOINT_LIMITS, TEAMS, TIMEOUTS, ArenaConfig, PhysicsConfig, RewardConfig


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
