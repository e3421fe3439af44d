"""MLPTeamPolicy: shapes for any team size, shared parameters, Gaussian log-probs, critic modes."""
import math

import pytest
import torch

from eama.models.mlp import MLPTeamPolicy


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_shapes_any_team_size(n):
    m = MLPTeamPolicy(obs_dim=7, act_dim=3, n_agents=n, hidden=[16])
    obs = torch.randn(4, 6, n, 7)
    a, lp, v = m.act(obs)
    assert a.shape == (4, 6, n, 3) and lp.shape == (4, 6, n) and v.shape == (4, 6, n, 1)
    d, v2 = m.dist(obs, a)
    assert d.batch_shape == (4, 6, n) and d.event_shape == (3,)
    torch.testing.assert_close(d.log_prob(a), lp)


def test_parameters_shared_across_agents_and_log_prob_by_hand():
    m = MLPTeamPolicy(obs_dim=5, act_dim=2, n_agents=3, hidden=[8], std_init=0.7)
    obs = torch.randn(3, 5)
    same = obs[0].expand(3, 5)  # every agent sees the same observation -> identical outputs
    d, v = m.dist(same)
    torch.testing.assert_close(d.mean[0], d.mean[1])
    torch.testing.assert_close(v[0], v[2])
    # Independent Normal log-prob computed by hand: state-independent std = std_init at init.
    a = torch.randn(3, 2)
    d, _ = m.dist(obs)
    mu = d.mean
    expected = (-((a - mu) ** 2) / (2 * 0.7 ** 2) - math.log(0.7) - 0.5 * math.log(2 * math.pi)).sum(-1)
    torch.testing.assert_close(d.log_prob(a), expected)
    torch.testing.assert_close(d.stddev, torch.full_like(mu, 0.7))


def test_deterministic_act_is_mean_and_obs_norm_applies():
    m = MLPTeamPolicy(obs_dim=4, act_dim=2, n_agents=2, hidden=[8])
    obs = torch.randn(10, 2, 4) * 3 + 5
    a, _, _ = m.act(obs, deterministic=True)
    d, _ = m.dist(obs)
    torch.testing.assert_close(a, d.mean)
    m.obs_norm.update(obs)
    d2, _ = m.dist(obs)
    assert not torch.allclose(d.mean, d2.mean)  # the normaliser is inside the model


def test_local_vs_centralised_critic():
    torch.manual_seed(1)
    local = MLPTeamPolicy(obs_dim=4, act_dim=2, n_agents=3, hidden=[8])
    cent = MLPTeamPolicy(obs_dim=4, act_dim=2, n_agents=3, hidden=[8], centralised_critic=True)
    obs = torch.randn(5, 3, 4)
    obs2 = obs.clone()
    obs2[:, 2] += 1.0  # change only agent 2's observation
    # Local critic: agent 0's value ignores teammates; centralised: it depends on them.
    torch.testing.assert_close(local.value(obs)[:, 0], local.value(obs2)[:, 0])
    assert not torch.allclose(cent.value(obs)[:, 0], cent.value(obs2)[:, 0])
    assert cent.value(obs).shape == (5, 3, 1)


def test_bad_inputs_named():
    with pytest.raises(ValueError, match="activation"):
        MLPTeamPolicy(4, 2, 2, activation="swishy")
    with pytest.raises(ValueError, match="std_init"):
        MLPTeamPolicy(4, 2, 2, std_init=0.0)
    m = MLPTeamPolicy(4, 2, 2, hidden=[8])
    with pytest.raises(ValueError, match=r"\[\.\.\., 2, 4\]"):
        m.act(torch.randn(3, 3, 4))


def test_shared_trunk_is_one_mlp_under_two_linear_heads():
    m = MLPTeamPolicy(obs_dim=6, act_dim=3, n_agents=2, hidden=[16, 8], shared_trunk=True, std_init=1.0)
    widths = [(lin.in_features, lin.out_features) for lin in m.trunk if isinstance(lin, torch.nn.Linear)]
    assert widths == [(6, 16), (16, 8)]
    assert isinstance(m.actor, torch.nn.Linear) and (m.actor.in_features, m.actor.out_features) == (8, 3)
    assert isinstance(m.critic, torch.nn.Linear) and (m.critic.in_features, m.critic.out_features) == (8, 1)
    obs = torch.randn(5, 2, 6)
    d, v = m.dist(obs)
    # By hand: the same trunk features feed both heads.
    h = m.trunk(m.obs_norm(obs))
    torch.testing.assert_close(d.mean, m.actor(h))
    torch.testing.assert_close(v, m.critic(h))
    torch.testing.assert_close(m.value(obs), v)
    torch.testing.assert_close(d.base_dist.scale, torch.ones(5, 2, 3))  # log-std 0: std 1
    # A critic gradient moves the shared trunk; separate nets would leave the actor's alone.
    v.sum().backward()
    assert m.trunk[0].weight.grad.abs().sum() > 0
    sep = MLPTeamPolicy(obs_dim=6, act_dim=3, n_agents=2, hidden=[16, 8])
    sep.value(obs).sum().backward()
    assert sep.actor[0].weight.grad is None
    with pytest.raises(ValueError, match="shared_trunk and centralised_critic exclude each other"):
        MLPTeamPolicy(obs_dim=6, act_dim=3, n_agents=2, shared_trunk=True, centralised_critic=True)
