"""The sumo arena: m Ants vs n Bugs in MuJoCo, as a batched TorchRL environment."""
from __future__ import annotations

from eama.envs.arena import OUTCOME_ANTS, OUTCOME_BUGS, OUTCOME_DRAW, OUTCOME_ONGOING, SumoEnv
from eama.envs.config import EnvConfig, parse_scenario
from eama.envs.layout import CATEGORIES, ObsEntry, observation_layout, observation_size, quaternion_groups
from eama.envs.profiles import DEFAULT_PROFILE, PROFILES
from eama.envs.settings import REWARD_PRESETS, TEAMS
from eama.envs.specs import INFO, reward_terms

__all__ = ["make_env", "SumoEnv", "INFO", "reward_terms", "EnvConfig", "parse_scenario", "observation_layout", "observation_size",
           "quaternion_groups", "ObsEntry", "CATEGORIES", "TEAMS", "REWARD_PRESETS", "OUTCOME_ONGOING",
           "OUTCOME_ANTS", "OUTCOME_BUGS", "OUTCOME_DRAW", "PROFILES", "DEFAULT_PROFILE"]


def make_env(scenario: str = "2a1b", num_envs: int = 1, seed: int | None = 0, device: str = "cpu",
             profile: str = DEFAULT_PROFILE, revision: int | None = None, **overrides) -> SumoEnv:
    """Build the arena for `scenario` ("2a1b", "3a1b", "3a2b" or any "{m}a{n}b") in a profile
    ("authors": the task the paper's authors ran, the default; "paper": the paper's text), as it
    was in `revision` (None: the profile's latest; eama.envs.profiles).

    Overrides reach every `EnvConfig` field: `ants_reward="stage2"`, `bugs_reward="composite"`,
    `arena__radius=3.0`, `physics__substeps=2`, `ant__max_torque=8.0`, ...
    `physics__backend="warp"` steps the worlds with MuJoCo Warp on `device` (the gpu extra); with the
    default "c" they step on the CPU and the env hands its tensors to `device`.
    """
    cfg = EnvConfig.from_overrides(scenario, profile=profile, revision=revision, **overrides)
    return SumoEnv(cfg, num_envs=num_envs, seed=seed, device=device)
