"""Observation index names/categories and quaternion groups, from the environment's layout
(`eama.envs.observation_layout`) when it is importable, else plain index labels."""
from __future__ import annotations

from dataclasses import dataclass

CATEGORY_COLORS = {"self": "tab:blue", "teammate": "tab:green", "opponent": "tab:red", "rule": "tab:orange",
                   "unknown": "tab:gray"}


@dataclass(frozen=True)
class ObsLabels:
    names: list[str]
    categories: list[str]

    def describe(self, idx: int) -> str:
        return f"{idx}: {self.names[idx]}"


def obs_labels(num_ants: int, num_bugs: int, team: str, agent: int, obs_dim: int) -> ObsLabels:
    """Names/categories of agent `agent`'s observation indices (generic labels if the env's layout
    is unavailable or does not match obs_dim)."""
    try:
        from eama.envs import observation_layout
        lay = observation_layout(num_ants, num_bugs, team, agent)
        if len(lay) == obs_dim:
            return ObsLabels([e.name for e in lay], [e.category for e in lay])
    except (ImportError, ValueError):
        pass
    return ObsLabels([f"obs[{i}]" for i in range(obs_dim)], ["unknown"] * obs_dim)


def quat_groups(num_ants: int, num_bugs: int, team: str, obs_dim: int) -> list[list[int]]:
    """Quaternion index groups (identical for every agent of a team: same block structure).

    From the env layout; if it is unavailable, from the paper's A.7 structure: self quaternion at
    3..6, then each other-agent block (27 numbers for an ant, 35 for a bug) starting pos3+quat4.
    """
    try:
        from eama.envs import quaternion_groups
        groups = quaternion_groups(num_ants, num_bugs, team, 0)
        if all(max(g) < obs_dim for g in groups):
            return [list(g) for g in groups]
    except (ImportError, ValueError):
        pass
    groups, start = [[3, 4, 5, 6]], {"ants": 32, "bugs": 40}[team]
    others = ["ants"] * (num_ants - (team == "ants")) + ["bugs"] * (num_bugs - (team == "bugs"))
    for o in others:
        groups.append([start + 3, start + 4, start + 5, start + 6])
        start += 27 if o == "ants" else 35
    if start != obs_dim:
        raise ValueError(f"paper layout for {num_ants}a{num_bugs}b ({team}) has {start} dims, model has {obs_dim}; "
                         "pass quaternion groups explicitly")
    return groups


def agent_names(team: str, n: int) -> list[str]:
    return [f"{'Ant' if team == 'ants' else 'Bug'}{i}" for i in range(n)]
