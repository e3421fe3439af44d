"""TorchRL wrappers (TeamActor / TeamCritic), make_team_policy and the team-model contract
(eama/models/registry.py), for every registered architecture."""
import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torchrl.envs.utils import ExplorationType, set_exploration_type

from eama.models import make_team_policy, team_dims
from eama.models.registry import model_spec, registered_models

ARCHS = list(registered_models())  # a model added to eama/models/ is checked here with its default options
_SMALL = {"mat": dict(d_model=16, d_ff=32), "mlp": dict(hidden=[16])}


def small(arch: str) -> dict:
    """Small options of the built-in archs; any other arch runs with its defaults."""
    return _SMALL.get(arch, {})


def _td(team, B, n, obs_dim):
    return TensorDict({team: TensorDict({"observation": torch.randn(B, n, obs_dim)}, [B, n])}, [B])


@pytest.mark.parametrize("arch", ARCHS)
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_rollout_log_prob_equals_get_dist(arch, n):
    """The log-prob written at rollout (autoregressive for MAT) equals ClipPPOLoss's get_dist one
    (one teacher-forced pass) on the stored actions."""
    pol = make_team_policy(arch, "bugs", {"obs_dim": 9, "act_dim": 12, "n_agents": n}, **small(arch))
    with torch.no_grad():  # trained-scale weights: at the 0.01-gain init later agents barely see earlier actions
        for p in pol.model.parameters():
            p.add_(torch.randn_like(p) * 0.3)
    td = _td("bugs", 6, n, 9)
    pol.actor(td)
    assert td["bugs", "action"].shape == (6, n, 12)
    assert td["bugs", "action_log_prob"].shape == (6, n)
    assert td["bugs", "state_value"].shape == (6, n, 1)
    lp = pol.actor.get_dist(td).log_prob(td["bugs", "action"])
    torch.testing.assert_close(lp, td["bugs", "action_log_prob"], rtol=1e-5, atol=1e-5)
    # The critic view gives the same values as the rollout.
    v = pol.critic(td.clone())["bugs", "state_value"]
    torch.testing.assert_close(v, td["bugs", "state_value"])


@pytest.mark.parametrize("arch", ARCHS)
def test_team_model_contract(arch):
    """What the learner, the collector, evaluation and checkpoints call (eama/models/registry.py)."""
    from eama.models.normalization import RunningNorm
    from eama.storage.checkpoint import team_model

    n, obs_dim, act_dim = 3, 7, 4
    pol = make_team_policy(arch, "ants", {"obs_dim": obs_dim, "act_dim": act_dim, "n_agents": n}, **small(arch))
    m = pol.model
    assert isinstance(m, model_spec(arch).cls) and isinstance(m.obs_norm, RunningNorm)
    obs = torch.randn(2, 5, n, obs_dim)
    a, lp, v = m.act(obs)
    assert a.shape == (2, 5, n, act_dim) and lp.shape == (2, 5, n) and v.shape == (2, 5, n, 1)
    mean, _, v_det = m.act(obs, deterministic=True)
    d, v2 = m.dist(obs, mean)
    assert d.batch_shape == (2, 5, n) and d.event_shape == (act_dim,)
    torch.testing.assert_close(d.log_prob(a), lp, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(m.value(obs), v2)
    torch.testing.assert_close(v_det, v2)
    assert m.obs_norm.update(obs) == 0 and float(m.obs_norm.count) == 2 * 5 * n
    # Rebuilt from the checkpoint's model_kwargs (dims + options, plain values) by eama.storage.checkpoint.
    ck = {"teams": {"ants": {"arch": arch, "model_kwargs": pol.model_kwargs, "model_state": m.state_dict()}}}
    m2, arch2 = team_model(ck, "ants")
    assert arch2 == arch
    torch.testing.assert_close(m2.value(obs), m.value(obs))


@pytest.mark.parametrize("k", [0, 1, 2])
def test_mat_get_dist_causality(k):
    """Changing agent k's stored action never changes the distribution of agents <= k."""
    n = 4
    pol = make_team_policy("mat", "ants", {"obs_dim": 6, "act_dim": 3, "n_agents": n}, d_model=16, d_ff=32)
    # Larger weights than the 0.01-gain init so a dependency would be visible.
    with torch.no_grad():
        for p in pol.model.parameters():
            p.add_(torch.randn_like(p) * 0.3)
    td = _td("ants", 5, n, 6)
    pol.actor(td)
    d0 = pol.actor.get_dist(td)
    td2 = td.clone()
    td2["ants", "action"][:, k] += 1.0
    d1 = pol.actor.get_dist(td2)
    torch.testing.assert_close(d0.mean[:, : k + 1], d1.mean[:, : k + 1])
    assert not torch.allclose(d0.mean[:, k + 1:], d1.mean[:, k + 1:])


@pytest.mark.parametrize("arch", ARCHS)
def test_deterministic_mode_gives_means(arch):
    pol = make_team_policy(arch, "ants", {"obs_dim": 5, "act_dim": 8, "n_agents": 3}, **small(arch))
    td = _td("ants", 4, 3, 5)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        a1 = pol.actor(td.clone())["ants", "action"]
        a2 = pol.actor(td.clone())["ants", "action"]
    torch.testing.assert_close(a1, a2)
    s1 = pol.actor(td.clone())["ants", "action"]
    assert not torch.allclose(s1, a1)  # sampling by default
    if arch == "mlp":
        torch.testing.assert_close(a1, pol.actor.get_dist(td.set(("ants", "action"), a1)).mean)


@pytest.mark.parametrize("scenario", ["2a1b", "3a1b", "3a2b"])
@pytest.mark.parametrize("arch", ARCHS)
def test_built_from_env_specs_for_both_teams(scenario, arch):
    from eama.envs import make_env

    env = make_env(scenario, num_envs=2)
    m, n = env.team_sizes["ants"], env.team_sizes["bugs"]
    obs_dim = 5 + 27 * m + 35 * n
    assert team_dims("ants", env) == {"obs_dim": obs_dim, "act_dim": 8, "n_agents": m}
    assert team_dims("bugs", env) == {"obs_dim": obs_dim, "act_dim": 12, "n_agents": n}
    pols = [make_team_policy(arch, t, env, **small(arch)) for t in ("ants", "bugs")]
    policy = TensorDictSequential(*(p.actor for p in pols))
    td = policy(env.reset())
    td = env.step(td)  # the env accepts both teams' actions
    assert td["next", "ants", "reward"].shape == (2, m, 1)
    env.close()


def test_unknown_arch_and_bad_kwargs():
    with pytest.raises(ValueError, match="unknown arch 'gru'"):
        make_team_policy("gru", "ants", {"obs_dim": 4, "act_dim": 2, "n_agents": 1})
    with pytest.raises(TypeError, match="bad model options for arch 'mlp'"):
        make_team_policy("mlp", "ants", {"obs_dim": 4, "act_dim": 2, "n_agents": 1}, d_model=3)


def test_mat_attends_over_the_teammates_of_its_own_world_only():
    """The public code's MAT mixed agents of different worlds into one "team" (a batching defect);
    eama's groups each world's agents: changing one ant's observation in world 1 moves the other
    ants' actions in world 1 (attention, autoregression) and nothing in worlds 0 and 2."""
    from eama.envs import make_env

    torch.manual_seed(0)
    env = make_env("3a2b", num_envs=3, seed=0)
    pol = make_team_policy("mat", "ants", env, d_model=16, d_ff=32)
    with torch.no_grad():  # weights at a trained-like scale, so attention is far from uniform
        for p in pol.model.parameters():
            p.mul_(4.0)
    td = env.reset()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        a = pol.actor(td.clone())["ants", "action"]
        td2 = td.clone()
        td2["ants", "observation"][1, 2] += torch.randn(156)  # ant 2 of world 1 only (not a constant: the
        # embedding's LayerNorm would remove a uniform shift)
        b = pol.actor(td2)["ants", "action"]
    assert torch.equal(a[0], b[0]) and torch.equal(a[2], b[2])
    assert (a[1, 0] - b[1, 0]).abs().max() > 1e-6 and (a[1, 1] - b[1, 1]).abs().max() > 1e-6
    env.close()
