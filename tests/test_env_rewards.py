"""Reward terms against values recomputed independently from the observations and from a
plain mujoco.mj_step re-simulation."""
import math

import mujoco
import numpy as np
import pytest
import torch

from eama.envs import make_env
from eama.envs.rewards import TERMS, TeamFrame, chase
from eama.envs.specs import reward_terms


def _random_rollout(env, steps, seed=0):
    """Yields (obs_before, next) pairs under random actions."""
    g = torch.Generator().manual_seed(seed)
    td = env.reset()
    for _ in range(steps):
        for team in ("ants", "bugs"):
            shape = env.action_spec[team, "action"].shape
            td[team, "action"] = torch.rand(shape, generator=g) * 2 - 1
        before = td.clone()
        td = env.step(td)
        nxt = td["next"]
        yield before, nxt
        td = env.step_mdp(td)


def test_stage1_reward_is_progress_towards_centre():
    env = make_env("2a1b", profile="paper", num_envs=4, ants_reward="stage1", bugs_reward="stage1")
    for before, nxt in _random_rollout(env, 30):
        for team in ("ants", "bugs"):
            xy0 = before[team, "observation"][..., 0:2].double()
            xy1 = nxt[team, "observation"][..., 0:2].double()
            expected = 10.0 * (xy0.norm(dim=-1) - xy1.norm(dim=-1)) * before[team, "info", "alive"][..., 0]
            assert torch.allclose(nxt[team, "reward"][..., 0].double(), expected, atol=1e-4)
            assert torch.equal(nxt[team, "reward"], nxt[team, "info", "reward_center_progress"])


def test_stage2_reward_chases_first_alive_opponent():
    env = make_env("2a1b", profile="paper", num_envs=4, ants_reward="stage2", bugs_reward="stage2")
    seen_positive = 0
    for before, nxt in _random_rollout(env, 30, seed=1):
        # Bug's target: Ant0 while alive (its block starts at 40 in the bug's observation), else Ant1 (at 67).
        b0 = before["bugs", "observation"][:, 0, 0:2].double()
        b1 = nxt["bugs", "observation"][:, 0, 0:2].double()
        ant0_alive = before["ants", "info", "alive"][:, 0, 0]
        target = torch.where(ant0_alive[:, None], nxt["bugs", "observation"][:, 0, 40:42].double(),
                             nxt["bugs", "observation"][:, 0, 67:69].double())
        expected = 10.0 * ((target - b0) * (b1 - b0)).sum(-1).clamp_min(0) * before["bugs", "info", "alive"][:, 0, 0]
        assert torch.allclose(nxt["bugs", "reward"][:, 0, 0].double(), expected, atol=1e-4)
        # Ants target Bug0: its block starts at 59 in a 2a1b ant observation.
        a0 = before["ants", "observation"][..., 0:2].double()
        a1 = nxt["ants", "observation"][..., 0:2].double()
        bug = nxt["ants", "observation"][..., 59:61].double()
        expected = 10.0 * ((bug - a0) * (a1 - a0)).sum(-1).clamp_min(0) * before["ants", "info", "alive"][..., 0]
        assert torch.allclose(nxt["ants", "reward"][..., 0].double(), expected, atol=1e-4)
        seen_positive += int((expected > 0).sum())
    assert seen_positive > 0


def test_chase_term_by_hand():
    # Agent at (0,0) -> (1,0); opponent 0 is out, opponent 1 at (3, 4): v_target=(3,4), v_dir=(1,0) -> 3
    frame = TeamFrame(rank_spread=1.0, xy=torch.tensor([[[1.0, 0.0]]]), prev_xy=torch.zeros(1, 1, 2), quat=torch.zeros(1, 1, 4),
                      joint_pos=torch.zeros(1, 1, 8), torque=torch.zeros(1, 1, 8),
                      opp_xy=torch.tensor([[[-9.0, 0.0], [3.0, 4.0]]]), opp_alive=torch.tensor([[False, True]]),
                      rank=torch.zeros(1, 1), finished=torch.zeros(1, 1, dtype=torch.bool), n_total=3, r_win=1000.0,
                      limit_tolerance=0.01)
    assert chase(frame).item() == pytest.approx(3.0)
    frame.xy = torch.tensor([[[-1.0, 0.0]]])  # moving away: clipped at 0
    assert chase(frame).item() == 0.0


def _yaw(q):
    w, x, y, z = q.unbind(-1)
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def test_composite_dense_terms_from_observations():
    env = make_env("2a1b", profile="paper", num_envs=4, ants_reward="composite", bugs_reward="composite")
    for before, nxt in _random_rollout(env, 20, seed=2):
        for team, nj in (("ants", 8), ("bugs", 12)):
            o = nxt[team, "observation"].double()
            alive = before[team, "info", "alive"][..., 0].double()
            terms = {k: v[..., 0].double() for k, v in reward_terms(nxt, team).items()}
            assert torch.allclose(terms["center"], 20.0 * torch.exp(-o[..., 0:2].norm(dim=-1)) * alive, atol=1e-4)
            flip = (_yaw(o[..., 3:7]).abs() < math.pi / 4).double()
            assert torch.allclose(terms["flip"], -10.0 * flip * alive, atol=1e-6)
            at_limit = (o[..., 13:13 + nj].abs() >= 0.99).sum(-1).double()
            assert torch.allclose(terms["joint_limit"], -0.1 * at_limit * alive, atol=1e-6)
            total = sum(terms.values())
            assert torch.allclose(nxt[team, "reward"][..., 0].double(), total, atol=1e-3)


def test_torque_terms_and_physics_match_plain_mj_step():
    env = make_env("2a1b", profile="paper", num_envs=1, ants_reward="composite", bugs_reward="composite", seed=5)
    td = env.reset()
    td = env.rand_action(td)
    td = env.rand_action(env.step_mdp(env.step(td)))  # one step in: a non-trivial state
    state0 = env.sim.state.copy()[0]
    nxt = env.step(td)["next"]
    ctrl = env.sim.ctrl[0, 0].copy()
    m = env.world.model
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    d.ctrl[:] = ctrl
    forces = []
    for _ in range(env.sim.substeps):
        mujoco.mj_step(m, d)
        forces.append(d.actuator_force.copy())
    f = np.mean(forces, axis=0)
    np.testing.assert_allclose(env.sim.state[0, env.world.qpos_offset:env.world.qpos_offset + m.nq], d.qpos, atol=1e-8)
    ants_f = torch.as_tensor(f[:16]).reshape(2, 8)
    bug_f = torch.as_tensor(f[16:]).reshape(1, 12)
    for team, tf in (("ants", ants_f), ("bugs", bug_f)):
        terms = reward_terms(nxt, team)
        assert torch.allclose(terms["torque"][0, :, 0].double(), -0.0025 * tf.pow(2).sum(-1), rtol=1e-4)
        assert torch.allclose(terms["motion"][0, :, 0].double(), -torch.exp(-tf.abs().sum(-1)), rtol=1e-4, atol=1e-12)


def test_zero_scale_switches_a_term_off_and_unknown_term_fails():
    env = make_env("2a1b", profile="paper", num_envs=1, ants_reward__preset="composite", ants_reward__scales={"flip": 0.0})
    td = env.reset()
    assert "flip" not in reward_terms(td, "ants")
    assert "flip" in reward_terms(td, "bugs")
    with pytest.raises(ValueError, match="unknown reward term"):
        make_env("2a1b", profile="paper", ants_reward__scales={"dance": 1.0})
    with pytest.raises(ValueError, match="unknown reward preset"):
        make_env("2a1b", profile="paper", ants_reward="stage3")


def test_teams_pick_rewards_independently():
    env = make_env("2a1b", profile="paper", num_envs=1, ants_reward="stage2", bugs_reward="composite")
    td = env.reset()
    assert set(reward_terms(td, "ants")) == {"chase"}
    assert set(reward_terms(td, "bugs")) == {"center", "joint_limit", "torque", "motion", "flip", "rank"}


@pytest.mark.parametrize("name", list(TERMS))  # eama's terms, and one added to eama/envs/rewards.py
def test_every_registered_term_is_reported_and_summed(name):
    """Switched on for the ants, a term is reported under its name, finite and [B, n, 1] for both teams'
    steps, and the ants' reward is the sum of their reported terms; switched off, it is not computed."""
    env = make_env("2a1b", num_envs=3, seed=1, arena__episode_steps=6, **{f"ants_reward__scales__{name}": 0.5})
    for _, nxt in _random_rollout(env, 8):
        terms = reward_terms(nxt, "ants")
        assert terms[name].shape == nxt["ants", "reward"].shape == (3, 2, 1)
        assert torch.isfinite(terms[name]).all()
        torch.testing.assert_close(sum(terms.values()), nxt["ants", "reward"])
    env.close()
    off = make_env("2a1b", num_envs=1, **{f"ants_reward__scales__{name}": 0.0})
    assert name not in reward_terms(off.reset(), "ants")
    off.close()
