"""Observation layout vs the paper's tables (appendix A.7) and hand-placed states."""
import math

import pytest
import torch

from eama.envs import make_env, observation_layout, observation_size, quaternion_groups
from tests.envtools import place


@pytest.mark.parametrize("scenario,m,n,size", [("2a1b", 2, 1, 94), ("3a1b", 3, 1, 121), ("3a2b", 3, 2, 156)])
def test_observation_sizes_match_paper(scenario, m, n, size):
    assert observation_size(m, n) == size
    for team in ("ants", "bugs"):
        assert len(observation_layout(m, n, team)) == size
    env = make_env(scenario, num_envs=2)
    td = env.reset()
    assert td["ants", "observation"].shape == (2, m, size)
    assert td["bugs", "observation"].shape == (2, n, size)


def _names(m, n, team="ants", agent=0):
    return [e.name for e in observation_layout(m, n, team, agent)]


def test_layout_3a2b_ant_matches_table_2():
    layout = observation_layout(3, 2, "ants")
    names = [e.name for e in layout]
    assert names[0:3] == ["Self.x", "Self.y", "Self.z"]
    assert names[3:7] == ["Self.qw", "Self.qx", "Self.qy", "Self.qz"]
    assert names[13] == "Self joint pos 0" and names[20] == "Self joint pos 7"
    assert names[21] == "Self joint vel 0" and names[28] == "Self joint vel 7"
    assert names[29] == "Self distance to border"
    assert names[30] == "Current border radius"
    assert names[31] == "Self below termination height"
    assert names[32] == "Ant1.x" and names[38] == "Ant1.qz"
    assert names[39:41] == ["Self.x - Ant1.x", "Self.y - Ant1.y"]
    assert names[57] == "Ant1 distance to border" and names[58] == "Ant1 below termination height"
    assert names[66:68] == ["Self.x - Ant2.x", "Self.y - Ant2.y"]
    assert names[86] == "Bug0.x"
    assert names[93:95] == ["Self.x - Bug0.x", "Self.y - Bug0.y"]
    assert names[95] == "Bug0 joint pos 0" and names[106] == "Bug0 joint pos 11"
    assert names[107] == "Bug0 joint vel 0" and names[118] == "Bug0 joint vel 11"
    assert names[119] == "Bug0 distance to border" and names[120] == "Bug0 below termination height"
    assert names[128:130] == ["Self.x - Bug1.x", "Self.y - Bug1.y"]
    assert names[154] == "Bug1 distance to border" and names[155] == "Bug1 below termination height"
    cats = [e.category for e in layout]
    assert set(cats[0:29]) == {"self"} and cats[30] == "rule"
    assert set(cats[32:57]) == {"teammate"} and set(cats[86:119]) == {"opponent"}


def test_layout_2a1b_and_3a1b_match_tables_3_4():
    names = _names(2, 1)
    assert names[59] == "Bug0.x" and names[66:68] == ["Self.x - Bug0.x", "Self.y - Bug0.y"]
    assert names[68] == "Bug0 joint pos 0" and names[92] == "Bug0 distance to border"
    assert names[93] == "Bug0 below termination height"
    names = _names(3, 1)
    assert names[86] == "Bug0.x" and names[93:95] == ["Self.x - Bug0.x", "Self.y - Bug0.y"]
    assert names[119] == "Bug0 distance to border" and names[120] == "Bug0 below termination height"


def test_bug_and_other_ant_layouts():
    # A bug sees itself (40), then the ants, then the other bugs.
    names = _names(3, 2, "bugs", 1)
    assert names[36] == "Self joint vel 11" and names[37] == "Self distance to border"
    assert names[40] == "Ant0.x" and names[47:49] == ["Self.x - Ant0.x", "Self.y - Ant0.y"]
    assert names[40 + 3 * 27] == "Bug0.x"
    # Ant1 sees Ant0 then Ant2.
    names = _names(3, 2, "ants", 1)
    assert names[32] == "Ant0.x" and names[59] == "Ant2.x"
    assert quaternion_groups(3, 2, "ants")[0] == [3, 4, 5, 6]
    assert len(quaternion_groups(3, 2, "ants")) == 5


def test_layout_bad_input():
    with pytest.raises(ValueError, match="team"):
        observation_layout(2, 1, "spiders")
    with pytest.raises(ValueError, match="agent index"):
        observation_layout(2, 1, "bugs", 1)
    with pytest.raises(ValueError, match="num_bugs"):
        observation_layout(2, 0, "ants")


def test_hand_placed_state_observation_3a2b():
    env = make_env("3a2b", num_envs=1)
    env.reset()
    w, qo, vo = env.world, env.world.qpos_offset, env.world.qvel_offset
    s = env.sim.state_t[0]
    yaw = math.pi / 2
    place(env, 0, 0, 1.0, 2.0, 0.5, yaw=yaw)
    ant0 = w.agents[0]
    s[vo + ant0.qvel[:6]] = torch.tensor([0.1, 0.2, 0.3, 1.0, 0.0, 0.0], dtype=torch.float64)  # body-frame ang vel
    hip_lo, hip_hi = ant0.joint_range[0]
    ankle_lo, ankle_hi = ant0.joint_range[1]
    s[qo + ant0.qpos[7]] = hip_hi
    s[qo + ant0.qpos[8]] = ankle_lo
    s[qo + ant0.qpos[9]] = 0.25 * hip_lo + 0.75 * hip_hi  # -> 0.5 scaled
    s[vo + ant0.qvel[6]] = 2.0
    place(env, 0, 1, 0.0, -1.0, 0.2)  # Ant1 below termination height
    place(env, 0, 3, -1.0, 0.5, 0.6)  # Bug0
    place(env, 0, 4, 2.0, -2.0)  # Bug1
    obs = env.observe()
    o = obs["ants", "observation"][0, 0].double()
    R = 4.5
    c = math.cos(yaw / 2)
    expect = {0: 1.0, 1: 2.0, 2: 0.5, 3: c, 4: 0.0, 5: 0.0, 6: math.sin(yaw / 2), 7: 0.1, 8: 0.2, 9: 0.3,
              # body x axis rotated +90 deg about z is world y
              10: 0.0, 11: 1.0, 12: 0.0, 13: 1.0, 14: -1.0, 15: 0.5, 21: 0.2 * 2.0,
              29: R - math.sqrt(5.0), 30: R, 31: 0.0,
              32: 0.0, 33: -1.0, 34: 0.2, 39: 1.0, 40: 3.0, 57: R - 1.0, 58: 1.0,
              86: -1.0, 87: 0.5, 88: 0.6, 93: 2.0, 94: 1.5, 119: R - math.sqrt(1.25),
              128: -1.0, 129: 4.0, 154: R - math.sqrt(8.0), 155: 0.0}
    for idx, value in expect.items():
        assert o[idx].item() == pytest.approx(value, abs=1e-5), (idx, observation_layout(3, 2, "ants")[idx].name)
    # Bug0's own view: 40-dim self block, then Ant0's block with Bug0.xy - Ant0.xy.
    b = obs["bugs", "observation"][0, 0].double()
    assert b[0:3].tolist() == pytest.approx([-1.0, 0.5, 0.6], abs=1e-6)
    assert b[37].item() == pytest.approx(R - math.sqrt(1.25), abs=1e-6) and b[38].item() == pytest.approx(R)
    assert b[40:43].tolist() == pytest.approx([1.0, 2.0, 0.5], abs=1e-6)
    assert b[47:49].tolist() == pytest.approx([-2.0, -1.5], abs=1e-6)
    # Ant0's joints as seen by Bug0: scaled hip = 1
    assert b[49].item() == pytest.approx(1.0, abs=1e-6)


def test_radius_shrinks_linearly_in_observation():
    env = make_env("2a1b", num_envs=1, arena__episode_steps=100)
    env.reset()
    for agent, (x, y) in enumerate([(0.5, 0.0), (-0.5, 0.0), (0.0, 0.7)]):
        place(env, 0, agent, x, y)
    td = env.action_spec.zero()
    for t in range(1, 6):
        nxt = env.step(td)["next"]
        assert nxt["ants", "observation"][0, 0, 30].item() == pytest.approx(4.5 * (1 - t / 100), abs=1e-6)
        td = nxt.exclude("ants", "bugs").update(env.action_spec.zero())
