"""Elimination, ranks, outcomes, parking and resets on scripted (hand-placed) trajectories."""
import pytest
import torch
from tensordict import TensorDict

from eama.envs import OUTCOME_ANTS, OUTCOME_BUGS, OUTCOME_DRAW, OUTCOME_ONGOING, make_env
from tests.envtools import place, step


def _centre(env, env_id=0):
    """Everyone well inside the ring and apart."""
    spots = [(1.5, 0.0), (-1.5, 0.0), (0.0, 1.5), (0.0, -1.5), (1.1, 1.1), (-1.1, -1.1), (1.1, -1.1)]
    for g in range(env.num_agents):
        place(env, env_id, g, *spots[g])


def test_ant_out_first_then_bug_ranks_and_outcome():
    env = make_env("2a1b", profile="paper", num_envs=1, ants_reward="composite", bugs_reward="composite")
    env.reset()
    _centre(env)
    place(env, 0, 0, 5.0, 0.0)  # Ant0 outside the ring
    nxt = step(env)
    # Ant0 is first out of 3 agents -> rank 3; the game goes on.
    assert nxt["ants", "info", "alive"][0, :, 0].tolist() == [False, True]
    assert nxt["ants", "terminated"][0, :, 0].tolist() == [True, False]
    assert nxt["ants", "info", "rank"][0, 0, 0].item() == 3
    assert not nxt["done"].item() and nxt["outcome"].item() == OUTCOME_ONGOING
    # Sparse rank reward delivered at its own elimination: r_win - (k-1) r_win / agentNum
    assert nxt["ants", "info", "reward_rank"][0, 0, 0].item() == pytest.approx(1000 - 2 * 1000 / 3, rel=1e-6)
    assert nxt["ants", "info", "reward_rank"][0, 1, 0].item() == 0.0
    # Removed from play: parked far outside, but others still see it where it left the ring.
    a0 = env.world.agents[0]
    parked_xy = env.sim.state_t[0, env.world.qpos_offset + a0.qpos[:2]]
    assert parked_xy.norm().item() > 30
    seen_by_ant1 = nxt["ants", "observation"][0, 1, 32:34]
    assert seen_by_ant1.norm().item() == pytest.approx(5.0, abs=0.1)

    place(env, 0, 2, 0.0, -6.0)  # the bug leaves the ring
    td = env.action_spec.zero()
    nxt = env.step(td)["next"]
    assert nxt["bugs", "info", "rank"][0, 0, 0].item() == 2
    assert nxt["ants", "info", "rank"][0, :, 0].tolist() == [3, 1]
    assert nxt["done"].item() and nxt["terminated"].item() and not nxt["truncated"].item()
    assert nxt["outcome"].item() == OUTCOME_ANTS
    assert nxt["ants", "terminated"][0, :, 0].tolist() == [True, True]
    assert nxt["bugs", "info", "reward_rank"][0, 0, 0].item() == pytest.approx(1000 - 1000 / 3, rel=1e-6)
    assert nxt["ants", "info", "reward_rank"][0, :, 0].tolist() == pytest.approx([0.0, 1000.0])


def test_bug_wiped_out_means_ants_win_and_survivors_share_rank_1():
    env = make_env("3a1b", profile="paper", num_envs=1)
    env.reset()
    _centre(env)
    place(env, 0, 3, 6.0, 0.0)
    nxt = step(env)
    assert nxt["outcome"].item() == OUTCOME_ANTS and nxt["done"].item()
    assert nxt["bugs", "info", "rank"][0, 0, 0].item() == 4
    assert nxt["ants", "info", "rank"][0, :, 0].tolist() == [1, 1, 1]


def test_ants_wiped_out_means_bugs_win():
    env = make_env("2a1b", profile="paper", num_envs=1)
    env.reset()
    _centre(env)
    place(env, 0, 0, 5.0, 0.0)
    place(env, 0, 1, -5.0, 0.0)
    nxt = step(env)
    assert nxt["outcome"].item() == OUTCOME_BUGS
    # Eliminated in the same step: they share the worse rank (3 agents alive just before).
    assert nxt["ants", "info", "rank"][0, :, 0].tolist() == [3, 3]
    assert nxt["bugs", "info", "rank"][0, 0, 0].item() == 1


def test_simultaneous_wipe_out_is_a_draw():
    env = make_env("1a1b", profile="paper", num_envs=1)
    env.reset()
    place(env, 0, 0, 5.0, 0.0)
    place(env, 0, 1, -5.0, 0.0)
    nxt = step(env)
    assert nxt["outcome"].item() == OUTCOME_DRAW and nxt["done"].item()
    assert nxt["ants", "info", "rank"][0, 0, 0].item() == 2 and nxt["bugs", "info", "rank"][0, 0, 0].item() == 2


def test_time_out_is_a_draw_with_everyone_rank_1():
    env = make_env("2a1b", profile="paper", num_envs=1, arena__episode_steps=3, ants_reward="composite")
    env.reset()
    for g, (x, y) in enumerate([(0.3, 0.0), (-0.3, 0.4), (0.0, -0.4)]):
        place(env, 0, g, x, y)
    td = env.action_spec.zero()
    for t in range(3):
        nxt = env.step(td)["next"]
        assert nxt["done"].item() == (t == 2)
    assert nxt["outcome"].item() == OUTCOME_DRAW
    assert nxt["ants", "info", "rank"][0, :, 0].tolist() == [1, 1] and nxt["bugs", "info", "rank"][0, 0, 0].item() == 1
    assert nxt["ants", "info", "reward_rank"][0, :, 0].tolist() == pytest.approx([1000.0, 1000.0])


def test_eliminated_agent_actions_are_ignored_and_it_earns_nothing():
    env = make_env("2a1b", profile="paper", num_envs=1, ants_reward="stage1")
    env.reset()
    _centre(env)
    place(env, 0, 0, 5.0, 0.0)
    step(env)
    before = env.sim.state_t[0].clone()
    td = env.action_spec.zero()
    td["ants", "action"][0, 0] = 1.0  # ignored: Ant0 is out
    nxt = env.step(td)["next"]
    assert nxt["ants", "reward"][0, 0, 0].item() == 0.0
    mid = torch.as_tensor(env.world.agents[0].joint_range.mean(1))
    assert torch.allclose(env.sim.ctrl_t[0, :, :8], mid.expand(env.sim.substeps, -1))
    a0 = env.world.agents[0]
    moved = (env.sim.state_t[0, env.world.qpos_offset + a0.qpos[:2]] - before[env.world.qpos_offset + a0.qpos[:2]])
    assert moved.norm().item() < 0.05


def test_partial_reset_leaves_other_envs_untouched():
    env = make_env("2a1b", profile="paper", num_envs=4, seed=3)
    env.reset()
    td = env.action_spec.zero()
    for _ in range(5):
        env.step(td)
    before = env.sim.state_t.clone()
    mask = torch.tensor([[False], [True], [False], [False]])
    env.reset(TensorDict({"_reset": mask}, batch_size=[4]))
    out = env.observe()
    assert env.step_count.tolist() == [5, 0, 5, 5]
    keep = [0, 2, 3]
    assert torch.equal(env.sim.state_t[keep], before[keep])
    assert not torch.equal(env.sim.state_t[1], before[1])
    assert out["episode_step"][:, 0].tolist() == [5, 0, 5, 5]


def test_a_team_reset_entry_alone_resets_only_its_worlds():
    env = make_env("2a1b", profile="paper", num_envs=3, seed=3)
    env.reset()
    td = env.action_spec.zero()
    for _ in range(4):
        env.step(td)
    before = env.sim.state_t.clone()
    team = torch.zeros(3, 1, 1, dtype=torch.bool)
    team[2] = True  # the bugs of world 2 ask for a reset; no root entry
    env.reset(TensorDict({"bugs": TensorDict({"_reset": team}, batch_size=[3])}, batch_size=[3]))
    assert env.step_count.tolist() == [4, 4, 0]
    assert torch.equal(env.sim.state_t[:2], before[:2])


def test_reset_clears_agent_done_and_ranks():
    env = make_env("2a1b", profile="paper", num_envs=1)
    env.reset()
    _centre(env)
    place(env, 0, 0, 5.0, 0.0)
    step(env)
    td = env.reset()
    assert not td["ants", "done"].any() and td["ants", "info", "alive"].all()
    assert (td["ants", "info", "rank"] == 0).all() and not td["done"].any()


def test_spawn_near_border_at_equal_angles():
    env = make_env("3a2b", profile="paper", num_envs=64, seed=1)
    env.reset()
    xy = env.sim.state_t[:, env.obs_builder.root_pos[:, :2]]
    r = xy.norm(dim=-1)
    r1 = 4.5 * (1 - 1 / 1000)  # the ring after the first step
    assert (r <= r1 - 0.25 + 1e-9).all() and (r >= r1 - 1.25 - 1e-9).all()
    angle = torch.atan2(xy[..., 1], xy[..., 0])
    gaps = torch.remainder(angle[:, 1:] - angle[:, :-1], 2 * torch.pi)
    assert torch.allclose(gaps, torch.full_like(gaps, 2 * torch.pi / 5), atol=1e-6)
    assert angle[:, 0].std() > 1.0  # random phase across envs


def test_same_seed_same_rollout_and_other_seed_differs():
    def run(seed):
        env = make_env("2a1b", profile="paper", num_envs=3, seed=seed)
        env.reset()
        g = torch.Generator().manual_seed(7)
        obs = []
        td = env.action_spec.zero()
        for _ in range(10):
            for team in ("ants", "bugs"):
                a = td[team, "action"]
                td[team, "action"] = torch.rand(a.shape, generator=g) * 2 - 1
            nxt = env.step(td)["next"]
            obs.append(nxt["ants", "observation"].clone())
        return torch.stack(obs)

    a, b, c = run(0), run(0), run(1)
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)


def test_short_arena_eliminates_nobody_on_the_first_step():
    # T = 16: the ring shrinks 0.28 m per step, more than the 0.25 m spawn margin measured from R0
    # would leave; the margin is measured from R(1), so an agent at rest is still in after step 1.
    env = make_env("3a2b", profile="paper", num_envs=128, seed=0, arena__episode_steps=16)
    env.reset()
    td = env.step(env.action_spec.zero())
    assert td["next", "ants", "info", "alive"].all() and td["next", "bugs", "info", "alive"].all()
