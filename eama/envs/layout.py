"""The paper's observation layout (appendix A.7) as data.

For an observer agent the observation is its self block followed by one block per other
agent in global order (ants 0..m-1, then bugs 0..n-1, skipping itself):

    self  : pos 3, quat 4 (w first), lin vel 3, ang vel 3 (world frame), joint pos (scaled to
            [-1, 1]), joint vel (x dof_velocity_scale), distance to border, current radius,
            below-termination-height flag                              -> 32 (ant), 40 (bug)
    other : pos 3, quat 4, self.xy - other.xy 2, joint pos, joint vel, its distance to border,
            its flag                                                   -> 27 (ant), 35 (bug)

so every agent of either team sees 5 + 27 m + 35 n numbers. Each entry carries a `source`
key that says which simulated quantity fills it; the environment turns the whole layout into
one gather index, so the names below and the numbers the policy sees cannot drift apart.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

JOINTS = {"ants": 8, "bugs": 12}  # actuated DOF per agent type
TEAM_OF_NAME = {"ants": "Ant", "bugs": "Bug"}
CATEGORIES = ("self", "teammate", "opponent", "rule")
QUAT_AXES = ("qw", "qx", "qy", "qz")  # w first
Row = tuple[str, str, str, tuple]  # an ObsEntry without its index: (name, category, agent, source)


@dataclass(frozen=True)
class ObsEntry:
    index: int
    name: str  # e.g. "Self.x", "Bug0 joint pos 3", "Self.xy - Ant1.xy (x)"
    category: str  # self / teammate / opponent / rule
    agent: str  # whose quantity it is: "Ant0", "Bug1", or "arena" for the radius
    source: tuple  # (quantity, agent global index, component) read by the env


def agent_order(num_ants: int, num_bugs: int) -> list[tuple[str, int]]:
    """Global agent order: [("ants", 0), ..., ("bugs", 0), ...]."""
    return [("ants", i) for i in range(num_ants)] + [("bugs", j) for j in range(num_bugs)]


def observation_size(num_ants: int, num_bugs: int) -> int:
    return 5 + 27 * num_ants + 35 * num_bugs


def _check_request(num_ants: int, num_bugs: int, team: str, agent: int) -> None:
    if team not in JOINTS:
        raise ValueError(f"unknown team {team!r}; expected one of {sorted(JOINTS)}")
    for label, value in (("num_ants", num_ants), ("num_bugs", num_bugs)):
        if value < 1:
            raise ValueError(f"{label} must be >= 1, got {value}")
    team_size = num_ants if team == "ants" else num_bugs
    if not 0 <= agent < team_size:
        raise ValueError(f"agent index {agent} out of range for {team_size} {team}")


def _joint_rows(label: str, category: str, owner: str, g: int, team: str) -> list[Row]:
    """Joint positions, then joint velocities, of agent `g` (global index) of `team`."""
    return ([(f"{label} joint pos {k}", category, owner, ("jpos", g, k)) for k in range(JOINTS[team])]
            + [(f"{label} joint vel {k}", category, owner, ("jvel", g, k)) for k in range(JOINTS[team])])


def _self_block(me: int, me_name: str, team: str) -> list[Row]:
    """The observer's own block: pose, velocities (world frame), joints, then its rule entries."""
    rows: list[Row] = []
    for quantity, axes in (("pos", "xyz"), ("quat", QUAT_AXES), ("linvel", ("vx", "vy", "vz")),
                           ("angvel", ("wx", "wy", "wz"))):
        rows += [(f"Self.{axis}", "self", me_name, (quantity, me, c)) for c, axis in enumerate(axes)]
    rows += _joint_rows("Self", "self", me_name, me, team)
    return rows + [("Self distance to border", "rule", me_name, ("dist", me, 0)),
                   ("Current border radius", "rule", "arena", ("radius", 0, 0)),
                   ("Self below termination height", "rule", me_name, ("flag", me, 0))]


def _other_block(me: int, g: int, other: str, other_team: str, category: str) -> list[Row]:
    """Another agent's block as the observer `me` sees it: pose, the xy offset, joints, rule entries."""
    rows: list[Row] = [(f"{other}.{axis}", category, other, ("pos", g, c)) for c, axis in enumerate("xyz")]
    rows += [(f"{other}.{axis}", category, other, ("quat", g, c)) for c, axis in enumerate(QUAT_AXES)]
    rows += [(f"Self.{axis} - {other}.{axis}", category, other, ("rel", me, g, c)) for c, axis in enumerate("xy")]
    rows += _joint_rows(other, category, other, g, other_team)
    return rows + [(f"{other} distance to border", "rule", other, ("dist", g, 0)),
                   (f"{other} below termination height", "rule", other, ("flag", g, 0))]


@lru_cache(maxsize=None)
def observation_layout(num_ants: int, num_bugs: int, team: str, agent: int = 0) -> tuple[ObsEntry, ...]:
    """Name, category and source of every observation index of `team`'s agent `agent`.

    The paper's tables (A.7) are the layouts of agent 0 of the ants.
    """
    _check_request(num_ants, num_bugs, team, agent)
    order = agent_order(num_ants, num_bugs)
    me = order.index((team, agent))
    names = [f"{TEAM_OF_NAME[t]}{i}" for t, i in order]
    entries = _self_block(me, names[me], team)
    for g, (other_team, _) in enumerate(order):  # one block per other agent, in global order
        if g != me:
            entries += _other_block(me, g, names[g], other_team, "teammate" if other_team == team else "opponent")
    layout = tuple(ObsEntry(i, *e) for i, e in enumerate(entries))
    assert len(layout) == observation_size(num_ants, num_bugs)
    return layout



def quaternion_groups(num_ants: int, num_bugs: int, team: str, agent: int = 0) -> list[list[int]]:
    """Index groups [w, x, y, z] of every quaternion in the observation (for slerp paths)."""
    groups: dict[str, list[int]] = {}
    for e in observation_layout(num_ants, num_bugs, team, agent):
        if e.source[0] == "quat":
            groups.setdefault(e.agent, []).append(e.index)
    return list(groups.values())
