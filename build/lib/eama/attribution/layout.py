"""Observation index names/categories and quaternion groups, read from the environment's layout
(`eama.envs.observation_layout`, `eama.envs.quaternion_groups`): one source of truth."""
from __future__ import annotations

from dataclasses import dataclass

# the env's categories (eama.envs.CATEGORIES); "unknown" only colours a category the figures do not know
CATEGORY_COLORS = {"self": "tab:blue", "teammate": "tab:green", "opponent": "tab:red", "rule": "tab:orange",
                   "unknown": "tab:gray"}


@dataclass(frozen=True)
class ObsLabels:
    names: list[str]
    categories: list[str]

    def describe(self, idx: int) -> str:
        return f"{idx}: {self.names[idx]}"


def _check_size(num_ants: int, num_bugs: int, team: str, obs_dim: int) -> None:
    from eama.envs import observation_size
    size = observation_size(num_ants, num_bugs)
    if size != obs_dim:
        raise ValueError(f"the env's {num_ants}a{num_bugs}b observation of {team} has {size} dims but the model "
                         f"takes {obs_dim}: the checkpoint does not match this scenario's layout")


def obs_labels(num_ants: int, num_bugs: int, team: str, agent: int, obs_dim: int) -> ObsLabels:
    """Names/categories of agent `agent`'s observation indices (ValueError if obs_dim is not the env's)."""
    from eama.envs import observation_layout
    _check_size(num_ants, num_bugs, team, obs_dim)
    lay = observation_layout(num_ants, num_bugs, team, agent)
    return ObsLabels([e.name for e in lay], [e.category for e in lay])


def quat_groups(num_ants: int, num_bugs: int, team: str, obs_dim: int) -> list[list[int]]:
    """Quaternion index groups (identical for every agent of a team: same block structure)."""
    from eama.envs import quaternion_groups
    _check_size(num_ants, num_bugs, team, obs_dim)
    return [list(g) for g in quaternion_groups(num_ants, num_bugs, team, 0)]


def agent_names(team: str, n: int) -> list[str]:
    return [f"{'Ant' if team == 'ants' else 'Bug'}{i}" for i in range(n)]
