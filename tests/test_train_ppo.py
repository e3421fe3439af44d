"""Per-team PPO on hand-built batches: the update lowers the loss, eliminated agents' steps carry
zero gradient, GAE bootstraps to zero at elimination, adaptive lr, frozen teams."""
import copy

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from eama.algo.ppo import TeamPPO
from eama.algo.registry import learner_step
from eama.models import make_team_policy
from eama.schema.config import AlgoConfig

B, T, N, OBS, ACT = 4, 6, 3, 5, 2


def _batch(policy, team="ants", dead_agent=0, dead_from=3):
    """[B, T] batch; `dead_agent` is eliminated at step dead_from-1 (terminated there), dead after."""
    obs = torch.randn(B, T, N, OBS)
    td = TensorDict({team: TensorDict({"observation": obs}, [B, T, N])}, [B, T])
    with torch.no_grad():
        policy.actor(td)
    alive = torch.ones(B, T, N, 1, dtype=torch.bool)
    alive[:, dead_from:, dead_agent] = False
    term = torch.zeros(B, T, N, 1, dtype=torch.bool)
    term[:, dead_from - 1:, dead_agent] = True
    td[team, "info", "alive"] = alive
    nxt = TensorDict({team: TensorDict({"observation": torch.randn(B, T, N, OBS), "reward": torch.randn(B, T, N, 1),
                                        "done": term.clone(), "terminated": term.clone()}, [B, T, N]),
                      "done": torch.zeros(B, T, 1, dtype=torch.bool),
                      "terminated": torch.zeros(B, T, 1, dtype=torch.bool)}, [B, T])
    td["next"] = nxt
    return td


def _policy(arch="mlp"):
    kw = {"mlp": dict(hidden=[32]), "mat": dict(d_model=16, d_ff=32)}[arch]
    return make_team_policy(arch, "ants", {"obs_dim": OBS, "act_dim": ACT, "n_agents": N}, **kw)


@pytest.mark.parametrize("arch", ["mlp", "mat"])
def test_update_lowers_loss_on_fixed_batch(arch):
    pol = _policy(arch)
    tr = TeamPPO(pol, AlgoConfig(minibatch_size=B * T, mini_epochs=1, lr_schedule="fixed", lr=1e-3))
    data = _batch(pol)
    tr.compute_advantages(data)
    flat = data.reshape(-1)

    def total():
        out = tr.loss(flat)
        return float((out["loss_objective"] + out["loss_critic"]).detach())

    before = total()
    for _ in range(15):
        tr.update(data)
    assert total() < before - 1e-3


def test_critic_term_is_rl_games_half_c_squared_error_over_live_steps():
    # rl_games (the paper's code): loss = policy + 0.5 * c * (v - R)^2, with c = 2 in Table 1.
    pol = _policy("mlp")
    tr = TeamPPO(pol, AlgoConfig(minibatch_size=B * T, critic_coeff=2.0, clip_value=False))
    data = _batch(pol, dead_agent=1, dead_from=3)
    tr.compute_advantages(data)
    flat = data.reshape(-1)
    out = tr.loss(flat)
    with torch.no_grad():
        v = pol.model.value(flat["ants", "observation"])
    live = flat["ants", "info", "alive"]
    sq = (v - flat["ants", "value_target"]).square()
    by_hand = 0.5 * 2.0 * sq[live].mean()
    assert float(out["loss_critic"]) == pytest.approx(float(by_hand), rel=1e-5)


def test_a_non_finite_minibatch_is_skipped_not_applied():
    pol = _policy("mlp")
    tr = TeamPPO(pol, AlgoConfig(minibatch_size=B * T, mini_epochs=2, lr_schedule="fixed"))
    data = _batch(pol)
    tr.compute_advantages(data)
    data["ants", "advantage"][0, 0, 0] = float("nan")  # poisons the (single) minibatch's loss
    before = [p.clone() for p in pol.model.parameters()]
    res = tr.update(data)
    assert res["nonfinite_steps"] == 2.0  # both mini-epochs skipped
    assert all(torch.equal(a, b) for a, b in zip(before, pol.model.parameters()))
    data["ants", "advantage"][0, 0, 0] = 0.0
    assert tr.update(data)["nonfinite_steps"] == 0.0
    assert any(not torch.equal(a, b) for a, b in zip(before, pol.model.parameters()))


def test_eliminated_agent_steps_have_zero_gradient():
    pol = _policy("mlp")
    tr = TeamPPO(pol, AlgoConfig(minibatch_size=B * T, entropy_coeff=0.01))
    data = _batch(pol, dead_agent=1, dead_from=3)
    tr.compute_advantages(data)
    flat = data.reshape(-1)
    obs = flat["ants", "observation"].clone().requires_grad_(True)
    flat["ants", "observation"] = obs
    out = tr.loss(flat)
    (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]).backward()
    g = obs.grad.reshape(B, T, N, OBS)
    # Dead steps (agent 1, t >= 3) contribute nothing; live ones do (incl. the elimination step t=2).
    assert torch.all(g[:, 3:, 1] == 0)
    assert torch.all(g[:, :3, 1].abs().sum(-1) > 0)
    assert torch.all(g[:, :, 0].abs().sum(-1) > 0)
    # Garbage in the dead steps' stored data does not change the parameter gradient either.
    def grads(d):
        pol.model.zero_grad()
        o = tr.loss(d.reshape(-1))
        (o["loss_objective"] + o["loss_critic"]).backward()
        return [p.grad.clone() for p in pol.model.parameters()]
    g1 = grads(data)
    junk = data.clone()
    for key in [("ants", "observation"), ("ants", "action"), ("ants", "advantage"), ("ants", "value_target")]:
        junk[key][:, 3:, 1] = 1e3
    g2 = grads(junk)
    for a, b in zip(g1, g2):
        torch.testing.assert_close(a, b)


def _raw_gae(dead_from, truncate_at=None):
    """GAE (gamma 0.9, lambda 0.8, no normalisation) on a hand-built batch: (data, V(s_t), V(s_t+1), r, A)."""
    pol = _policy("mlp")
    tr = TeamPPO(pol, AlgoConfig(minibatch_size=4, value_norm=False, normalize_advantage=False, gamma=0.9, lmbda=0.8))
    data = _batch(pol, dead_agent=0, dead_from=dead_from)
    if truncate_at is not None:
        data["next", "done"][:, truncate_at] = True  # root done without terminated: truncation
    v = data["ants", "state_value"].clone()
    with torch.no_grad():
        nv = pol.model.value(data["next", "ants", "observation"])
    tr.compute_advantages(data)
    return data, v, nv, data["next", "ants", "reward"], data["ants", "advantage"]


def test_gae_bootstraps_to_zero_at_elimination_and_never_crosses_it():
    data, v, nv, r, adv = _raw_gae(dead_from=3)
    # Agent 0 terminates at t=2: delta_2 = r_2 - V_2 (no bootstrap), advantage_2 = delta_2.
    torch.testing.assert_close(adv[:, 2, 0], r[:, 2, 0] - v[:, 2, 0])
    # t=1: delta_1 + gamma*lambda*A_2, with V(s_2) bootstrapped (not terminal yet).
    d1 = r[:, 1, 0] + 0.9 * nv[:, 1, 0] - v[:, 1, 0]
    torch.testing.assert_close(adv[:, 1, 0], d1 + 0.9 * 0.8 * adv[:, 2, 0])
    # Dead steps get advantage 0 (masked), live agent 1 at the batch end bootstraps from V(s_T).
    assert torch.all(adv[:, 3:, 0] == 0)
    torch.testing.assert_close(adv[:, T - 1, 1], r[:, T - 1, 1] + 0.9 * nv[:, T - 1, 1] - v[:, T - 1, 1])
    # value_target = advantage + value on live steps.
    torch.testing.assert_close(data["ants", "value_target"][:, :3, 0], adv[:, :3, 0] + v[:, :3, 0])


def test_root_done_ends_every_agents_trace():
    pol = _policy("mlp")
    tr = TeamPPO(pol, AlgoConfig(minibatch_size=4, value_norm=False, normalize_advantage=False))
    data = _batch(pol, dead_agent=0, dead_from=T)  # nobody eliminated inside the batch except at the end
    data["next", "done"][:, 2] = True
    data["next", "terminated"][:, 2] = True
    v = data["ants", "state_value"].clone()
    r = data["next", "ants", "reward"]
    tr.compute_advantages(data)
    torch.testing.assert_close(data["ants", "advantage"][:, 2, 1], r[:, 2, 1] - v[:, 2, 1])


def test_truncation_ends_the_trace_and_bootstraps_the_value_before_the_cut():
    # A truncated step (root done, not terminated: the ring's end under the authors' timeout, a diverged
    # world) stops GAE and bootstraps gamma * V(s_t), the state before the cut, as rl_games' value_bootstrap
    # adds gamma * values to the reward at time_outs: the state after it is out of the ring or a respawn.
    _, v, nv, r, adv = _raw_gae(dead_from=T, truncate_at=2)
    d2 = r[:, 2, 1] + 0.9 * v[:, 2, 1] - v[:, 2, 1]
    assert not torch.allclose(nv[:, 2, 1], v[:, 2, 1])  # the two bootstraps differ here
    torch.testing.assert_close(adv[:, 2, 1], d2)  # nothing from t=3 on
    d1 = r[:, 1, 1] + 0.9 * nv[:, 1, 1] - v[:, 1, 1]  # an ordinary step bootstraps V(s_{t+1})
    torch.testing.assert_close(adv[:, 1, 1], d1 + 0.9 * 0.8 * d2)
    # agent 0, eliminated on the cut step itself (the arena reports it done, not terminated, at a
    # truncating timeout): the same bootstrap, not one from its post-elimination state
    pol = _policy("mlp")
    tr = TeamPPO(pol, AlgoConfig(minibatch_size=4, value_norm=False, normalize_advantage=False, gamma=0.9, lmbda=0.8))
    data = _batch(pol, dead_agent=0, dead_from=3)
    data["next", "done"][:, 2] = True
    data["next", "ants", "terminated"][:, 2, 0] = False
    v, r = data["ants", "state_value"].clone(), data["next", "ants", "reward"]
    tr.compute_advantages(data)
    torch.testing.assert_close(data["ants", "advantage"][:, 2, 0], r[:, 2, 0] + 0.9 * v[:, 2, 0] - v[:, 2, 0])


def test_advantage_normalised_over_live_steps_only():
    pol = _policy("mlp")
    tr = TeamPPO(pol, AlgoConfig(minibatch_size=4))
    data = _batch(pol, dead_agent=2, dead_from=2)
    tr.compute_advantages(data)
    a = data["ants", "advantage"][data["ants", "info", "alive"]]
    assert abs(float(a.mean())) < 1e-5 and abs(float(a.std()) - 1) < 1e-4


def test_adaptive_lr_rule():
    pol = _policy("mlp")
    tr = TeamPPO(pol, AlgoConfig(minibatch_size=B * T, mini_epochs=1, lr=1e-3, kl_threshold=1e9))
    data = _batch(pol)
    tr.compute_advantages(data)
    tr.update(data)  # KL far below threshold / 2 -> lr * 1.5
    assert tr.lr == pytest.approx(1.5e-3)
    assert tr.optimizer.param_groups[0]["lr"] == pytest.approx(1.5e-3)
    tr.algo = AlgoConfig(minibatch_size=B * T, mini_epochs=1, kl_threshold=1e-12, lr_min=1.2e-3)
    tr.update(data)  # KL above 2x threshold -> 1.5e-3 / 1.5 = 1e-3, clamped at lr_min
    assert tr.lr == pytest.approx(1.2e-3)
    tr.algo = AlgoConfig(minibatch_size=B * T, mini_epochs=1, kl_threshold=1e9, lr_max=1.5e-3)
    tr.update(data)  # KL far below -> 1.8e-3, clamped at lr_max
    assert tr.lr == pytest.approx(1.5e-3) and tr.optimizer.param_groups[0]["lr"] == pytest.approx(1.5e-3)


def _learning_ants_frozen_bugs():
    """MLP ants that learn and MLP bugs that are frozen, on one two-team batch."""
    ants = _policy("mlp")
    bugs = make_team_policy("mlp", "bugs", {"obs_dim": OBS, "act_dim": ACT, "n_agents": N}, hidden=[8])
    data = _batch(ants)
    d2 = _batch(bugs, team="bugs")
    data["bugs"] = d2["bugs"]
    data["next", "bugs"] = d2["next", "bugs"]
    trs = {"ants": TeamPPO(ants, AlgoConfig(minibatch_size=8)),
           "bugs": TeamPPO(bugs, AlgoConfig(minibatch_size=8), frozen=True)}
    return ants, bugs, data, trs


def test_frozen_team_is_not_updated_and_minibatch_too_large_fails():
    ants, bugs, data, trs = _learning_ants_frozen_bugs()
    a0 = [p.clone() for p in ants.model.parameters()]
    b0 = [p.clone() for p in bugs.model.parameters()]
    m = learner_step(trs, data)
    assert "train/ants/loss_objective" in m and "train/bugs/loss_objective" not in m
    # Diagnostics: Gaussian entropy near its analytic value at init (std 0.5), non-negative KL.
    import math
    assert m["train/ants/policy_entropy"] == pytest.approx(ACT * (0.5 * math.log(2 * math.pi * math.e) + math.log(0.5)),
                                                           abs=0.05)
    assert m["train/ants/kl"] >= 0 and 0 <= m["train/ants/clip_fraction"] <= 1
    assert any((x != y).any() for x, y in zip(a0, ants.model.parameters()))
    assert all((x == y).all() for x, y in zip(b0, bugs.model.parameters()))
    with pytest.raises(ValueError, match="minibatch_size=100 is larger than the batch"):
        TeamPPO(ants, AlgoConfig(minibatch_size=100)).update(data)


def test_frozen_team_value_norm_and_weights_stay_bit_identical():
    ants, bugs, data, trs = _learning_ants_frozen_bugs()
    # A non-trivial frozen normaliser, as loaded from a checkpoint (fresh one: mean 0, var 1, count 0).
    trs["bugs"].value_norm.update(torch.tensor([[1.0], [3.0], [8.0]]))
    norm0 = {k: v.clone() for k, v in trs["bugs"].value_norm.state_dict().items()}
    model0 = {k: v.clone() for k, v in bugs.model.state_dict().items()}  # parameters and obs statistics
    bugs_value0 = data["bugs", "state_value"].clone()
    ants_norm0 = {k: v.clone() for k, v in trs["ants"].value_norm.state_dict().items()}
    m = learner_step(trs, data)
    for k, v in trs["bugs"].value_norm.state_dict().items():
        assert torch.equal(v, norm0[k]), k
    for k, v in bugs.model.state_dict().items():
        assert torch.equal(v, model0[k]), k
    assert not any(k.startswith("train/bugs/") for k in m)  # no critic pass, no diagnostics
    assert ("bugs", "advantage") not in data.keys(True) and torch.equal(data["bugs", "state_value"], bugs_value0)
    # The trained team's normaliser did absorb the batch's live old values and targets (B*T*N - B*(T-3) of
    # each: algo.value_stats=values_and_returns, the default).
    assert trs["ants"].algo.value_stats == "values_and_returns"
    assert float(trs["ants"].value_norm.count) == float(ants_norm0["count"]) + 2 * (B * T * N - B * (T - 3))
    assert "train/ants/explained_variance" in m


def test_running_norm_leaves_non_finite_rows_out_and_says_how_many():
    from eama.models.normalization import RunningNorm

    norm = RunningNorm(2)
    x = torch.tensor([[1.0, 2.0], [float("nan"), 0.0], [3.0, 6.0], [0.0, float("inf")]])
    assert norm.update(x) == 2
    # Statistics of the two finite rows only, by hand: mean (2, 4), population var (1, 4).
    torch.testing.assert_close(norm.mean, torch.tensor([2.0, 4.0]))
    torch.testing.assert_close(norm.var, torch.tensor([1.0, 4.0]))
    assert float(norm.count) == 2.0


def test_update_is_invariant_to_reward_scale():
    """rl_games' reward_shaper.scale_value (0.01 in the authors' runs) times every reward: with value
    and advantage normalisation, and the return statistics scaled alike, the update is the same."""
    import copy

    torch.manual_seed(0)
    pol = _policy("mlp")
    data = _batch(pol)
    pol2 = copy.deepcopy(pol)
    trainers = []
    for p, scale in ((pol, 1.0), (pol2, 0.01)):
        tr = TeamPPO(p, AlgoConfig(minibatch_size=B * T, mini_epochs=2, lr_schedule="fixed", lr=1e-3,
                                   reward_scale=scale))
        tr.value_norm.mean.fill_(3.0 * scale)  # statistics of returns seen so far, in the same units
        tr.value_norm.var.fill_(2500.0 * scale ** 2)  # std 50 (0.5 scaled): the normaliser eps (1e-5) is negligible
        tr.value_norm.count.fill_(100.0)
        trainers.append(tr)
    d1, d2 = data.clone(), data.clone()
    trainers[0].compute_advantages(d1)
    trainers[1].compute_advantages(d2)
    torch.testing.assert_close(d1["ants", "advantage"], d2["ants", "advantage"], rtol=1e-3, atol=1e-4)
    torch.testing.assert_close(d1["ants", "value_target"], d2["ants", "value_target"], rtol=1e-3, atol=1e-4)
    g = [torch.Generator().manual_seed(1), torch.Generator().manual_seed(1)]
    trainers[0].update(d1, generator=g[0])
    trainers[1].update(d2, generator=g[1])
    for (k, a), (_, b) in zip(pol.model.state_dict().items(), pol2.model.state_dict().items()):
        torch.testing.assert_close(a, b, rtol=1e-3, atol=1e-5, msg=k)
    # Without the normalisers the scale is not neutral: the critic's targets shrink 100x.
    raw = [TeamPPO(copy.deepcopy(pol), AlgoConfig(value_norm=False, normalize_advantage=False, reward_scale=s))
           for s in (1.0, 0.01)]
    e1, e2 = data.clone(), data.clone()
    raw[0].compute_advantages(e1)
    raw[1].compute_advantages(e2)
    assert not torch.allclose(e1["ants", "value_target"], e2["ants", "value_target"], atol=1e-2)


def test_truncation_bootstrap_after_is_torchrls_and_what_stored_configs_without_it_ran():
    """algo.truncation_bootstrap=after: gamma V(s_t+1) at a cut (TorchRL's GAE, eama's until the option
    existed); a stored config without the key (the revision-2 campaign's, 55c67cd) loads as 'after', a new
    one defaults to 'before', and anything else is a one-line error naming both."""
    import json
    from pathlib import Path

    from eama.schema.config import Config, ConfigError, from_dict

    pol = _policy("mlp")
    tr = TeamPPO(pol, AlgoConfig(minibatch_size=4, value_norm=False, normalize_advantage=False, gamma=0.9, lmbda=0.8,
                                 truncation_bootstrap="after"))
    data = _batch(pol, dead_agent=0, dead_from=T)
    data["next", "done"][:, 2] = True
    v, r = data["ants", "state_value"].clone(), data["next", "ants", "reward"]
    with torch.no_grad():
        nv = pol.model.value(data["next", "ants", "observation"])
    tr.compute_advantages(data)
    torch.testing.assert_close(data["ants", "advantage"][:, 2, 1], r[:, 2, 1] + 0.9 * nv[:, 2, 1] - v[:, 2, 1])
    run = Path(__file__).resolve().parents[1] / "experiments/laptop-r2/runs/3a2b/mat-cur_vs_mat-cur-s0/config.json"
    stored = json.loads(run.read_text())
    assert "truncation_bootstrap" not in stored["algo"] and from_dict(stored).algo.truncation_bootstrap == "after"
    assert Config().algo.truncation_bootstrap == "before"
    cfg = Config()
    cfg.algo.truncation_bootstrap = "next"
    with pytest.raises(ConfigError, match=r"algo.truncation_bootstrap='next' unknown; expected 'before'"):
        cfg.validate()


def test_logged_entropy_and_clip_fraction_are_over_live_agent_steps():
    """Dead agents' stored log-probabilities (garbage: the collector acts for them too) change nothing that
    is logged: clip fraction and KL are means over live agent-steps. By hand: the first minibatch's clip
    fraction is the share of live rows whose log-ratio leaves the clip bounds. (The built-in heads' entropy
    does not depend on the row, so masking it is tested on masked_mean itself.)"""
    from eama.algo.ppo import masked_mean

    x = torch.tensor([[1.0, 5.0], [3.0, 7.0]])
    assert float(masked_mean(x, torch.tensor([[[True], [False]], [[True], [True]]]))) == pytest.approx((1 + 3 + 7) / 3)
    import copy
    import math

    def run(junk):
        pol = _policy("mlp")
        torch.manual_seed(0)
        for p in pol.model.parameters():
            torch.nn.init.normal_(p, std=0.3)
        tr = TeamPPO(pol, AlgoConfig(minibatch_size=B * T, mini_epochs=1, normalize_advantage=False))
        torch.manual_seed(1)
        data = _batch(pol, dead_agent=1, dead_from=3)
        data["ants", "action_log_prob"] += 0.3 * torch.randn_like(data["ants", "action_log_prob"])  # some clipped
        if junk:
            data["ants", "action_log_prob"][:, 3:, 1] -= 50.0  # log-ratio +50 on dead rows: all clipped
        tr.compute_advantages(data)
        before = copy.deepcopy(data)
        stats = tr.update(data, generator=torch.Generator().manual_seed(0))
        return stats, before, tr

    clean, data, tr = run(False)
    dirty, _, _ = run(True)
    for key in ("clip_fraction", "kl"):
        assert dirty[key] == pytest.approx(clean[key], rel=1e-6), key
    # the clip fraction by hand, on a fresh copy of the same learner before its step
    pol = _policy("mlp")
    torch.manual_seed(0)
    for p in pol.model.parameters():
        torch.nn.init.normal_(p, std=0.3)
    with torch.no_grad():
        d, _ = pol.model.dist(data["ants", "observation"], data["ants", "action"])
        lw = d.log_prob(data["ants", "action"]) - data["ants", "action_log_prob"]
    live = data["ants", "info", "alive"].squeeze(-1)
    out = (lw > math.log(1.2)) | (lw < math.log(0.8))  # outside the ratio's clip [0.8, 1.2]
    assert 0 < float(out[live].float().mean()) < 1
    assert clean["clip_fraction"] == pytest.approx(float(out[live].float().mean()), abs=1e-6)


def test_the_value_normaliser_clamps_standardised_targets_and_values_as_rl_games():
    """algo.value_norm_clip (rl_games' RunningMeanStd: 5): targets and old values are clamped to +-5 in
    standardised units, critic outputs before de-standardising; null leaves both alone."""
    pol = _policy("mlp")
    clamped, free = (TeamPPO(pol, AlgoConfig(minibatch_size=B * T, value_norm_clip=c)) for c in (5.0, None))
    for tr in (clamped, free):  # return statistics mean 1, var 4 (std ~2), set by hand
        tr.value_norm.mean.fill_(1.0)
        tr.value_norm.var.fill_(4.0)
    returns = torch.tensor([31.0, -29.0, 5.0])  # (r - 1) / 2: 15, -15, 2
    torch.testing.assert_close(clamped._norm(returns), torch.tensor([5.0, -5.0, 2.0]), atol=1e-4, rtol=0)
    torch.testing.assert_close(free._norm(returns), torch.tensor([15.0, -15.0, 2.0]), atol=1e-4, rtol=0)
    values = torch.tensor([7.0, -1.0])  # 7 clamps to 5: 5 * 2 + 1 = 11; -1: -2 + 1 = -1
    torch.testing.assert_close(clamped._denorm(values), torch.tensor([11.0, -1.0]), atol=1e-4, rtol=0)
    torch.testing.assert_close(free._denorm(values), torch.tensor([15.0, -1.0]), atol=1e-4, rtol=0)
    data = _batch(pol)
    data["next", "ants", "reward"][0, 0, 0] = 1e4  # one return far beyond 5 standard deviations
    clamped.compute_advantages(data)
    target = data["ants", "value_target"]
    assert float(target.max()) == pytest.approx(5.0) and float(target.min()) >= -5.0


def test_a_stored_config_without_the_clamp_reads_back_unclamped_and_a_bad_one_is_named():
    from eama.schema.compose import compose_config
    from eama.schema.config import ConfigError, from_dict

    stored = compose_config([]).to_dict()
    assert stored["algo"]["value_norm_clip"] == 5.0
    del stored["algo"]["value_norm_clip"]
    assert from_dict(stored).algo.value_norm_clip is None
    with pytest.raises(ConfigError, match=r"algo.value_norm_clip must be a number > 0 or null \(no clamp\), got 0.0"):
        compose_config(["algo.value_norm_clip=0"]).validate()


def _merged(mean, var, count, x):
    """Running (mean, var, count) after the rows of x, merged by hand as one batch (population variance)."""
    n, m, v = len(x), float(np.mean(x)), float(np.var(x))
    total = count + n
    return mean + (m - mean) * n / total, (var * count + v * n + (m - mean) ** 2 * count * n / total) / total, total


def _known_value_stats(stats):
    """A learner whose value statistics are mean 1, var 4, count 10, a batch, and by hand its live mask,
    old values in return units and (gamma ~ 0) its return targets: the steps' rewards."""
    pol = _policy("mlp")
    tr = TeamPPO(pol, AlgoConfig(minibatch_size=B * T, value_norm_clip=None, gamma=1e-9, value_stats=stats))
    tr.value_norm.mean.fill_(1.0)
    tr.value_norm.var.fill_(4.0)
    tr.value_norm.count.fill_(10.0)
    data = _batch(pol)
    live = data["ants", "info", "alive"].squeeze(-1).numpy()
    v_real = data["ants", "state_value"].squeeze(-1).double().numpy() * np.sqrt(4.0 + tr.value_norm.eps) + 1.0
    return pol, tr, data, live, v_real, data["next", "ants", "reward"].squeeze(-1).double().numpy()


@pytest.mark.parametrize("stats", ["values_and_returns", "returns"])
def test_the_value_statistics_merge_old_values_then_returns_as_rl_games(stats):
    """algo.value_stats: rl_games' prepare_dataset (the authors') merges the batch's old values into the
    statistics and standardises them, then merges the returns and standardises those; `returns` merges
    the returns only. With gamma ~ 0 a return target is the step's reward, so both are known by hand."""
    pol, tr, data, live, v_real, r = _known_value_stats(stats)
    tr.compute_advantages(data)
    after_values = _merged(1.0, 4.0, 10, v_real[live]) if stats == "values_and_returns" else (1.0, 4.0, 10)
    mean, var, count = _merged(*after_values, r[live])
    assert float(tr.value_norm.count) == count
    assert float(tr.value_norm.mean) == pytest.approx(mean, rel=1e-5) and float(tr.value_norm.var) == pytest.approx(var, rel=1e-5)
    units = after_values if stats == "values_and_returns" else (mean, var)  # the old values' units
    eps = tr.value_norm.eps
    np.testing.assert_allclose(data["ants", "state_value"].squeeze(-1).numpy()[live],
                               (v_real[live] - units[0]) / np.sqrt(units[1] + eps), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(data["ants", "value_target"].squeeze(-1).numpy()[live],
                               (r[live] - mean) / np.sqrt(var + eps), rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("stats", ["values_and_returns", "returns"])
def test_explained_variance_and_left_out_rows_count_each_agent_step_once(stats):
    pol, tr, data, live, v_real, r = _known_value_stats(stats)
    ev = tr.prepare(data)["explained_variance"]
    assert ev == pytest.approx(1.0 - np.var(r[live] - v_real[live], ddof=1) / np.var(r[live], ddof=1), rel=1e-4)
    data = _batch(pol)
    data["ants", "state_value"][1, 2, 0] = float("nan")  # a live step's old value: GAE carries it back in time,
    # so the targets of steps 0, 1 and 2 of that agent are NaN: 3 rows left out, once each (not 1 + 3)
    assert tr.compute_advantages(data) == 3 and torch.isfinite(tr.value_norm.mean).all()


def test_a_stored_config_without_value_stats_reads_back_as_returns_and_a_bad_one_is_named():
    from eama.schema.compose import compose_config
    from eama.schema.config import ConfigError, from_dict

    stored = compose_config([]).to_dict()
    assert stored["algo"]["value_stats"] == "values_and_returns"
    del stored["algo"]["value_stats"]
    assert from_dict(stored).algo.value_stats == "returns"
    assert stored["algo"]["smooth_clamp"] is True
    del stored["algo"]["smooth_clamp"]
    assert from_dict(stored).algo.smooth_clamp is False  # what runs stored before the key ran: TorchRL's hard clamp
    with pytest.raises(ConfigError, match=r"algo.value_stats='both' unknown; expected 'values_and_returns'"):
        compose_config(["algo.value_stats=both"]).validate()


def _rl_games_actor_loss(r, adv, smooth, eps=0.2):
    """rl_games' actor_loss / smoothed_actor_loss (common_losses.py), written out: max(-A r, -A clamp(r))."""
    lo, hi = 1.0 - eps, 1.0 + eps
    clamped = 1 / (1 + torch.exp((-(r - lo) / (hi - lo) + 0.5) * 4)) * (hi - lo) + lo if smooth else r.clamp(lo, hi)
    return torch.max(-adv * r, -adv * clamped)


@pytest.mark.parametrize("smooth", [True, False])
def test_the_surrogate_clamps_the_ratio_smoothly_as_rl_games_or_hard_as_torchrl(smooth):
    """algo.smooth_clamp (the authors' yaml: use_smooth_clamp): the policy loss is rl_games'
    smoothed_actor_loss averaged over live agent-steps; false: its hard actor_loss (TorchRL's clamp)."""
    pol = _policy("mlp")
    torch.manual_seed(0)
    for p in pol.model.parameters():
        torch.nn.init.normal_(p, std=0.3)
    tr = TeamPPO(pol, AlgoConfig(minibatch_size=B * T, smooth_clamp=smooth, clip_epsilon=0.2))
    torch.manual_seed(1)
    data = _batch(pol, dead_agent=1, dead_from=3)
    data["ants", "action_log_prob"] += 0.3 * torch.randn_like(data["ants", "action_log_prob"])  # ratios off 1
    tr.compute_advantages(data)
    flat = data.reshape(-1)
    twin = copy.deepcopy(pol.model)  # the same weights, for rl_games' loss and its gradient by autograd
    out = tr.loss(flat)
    d, _ = twin.dist(flat["ants", "observation"], flat["ants", "action"])
    r = (d.log_prob(flat["ants", "action"]) - flat["ants", "action_log_prob"].squeeze(-1)).exp()
    adv = flat["ants", "advantage"].squeeze(-1)
    live = flat["ants", "info", "alive"].squeeze(-1)
    expected = {s: _rl_games_actor_loss(r, adv, s)[live].mean() for s in (True, False)}
    assert abs(float(expected[True] - expected[False])) > 1e-3  # the batch tells the two apart
    assert float(out["loss_objective"]) == pytest.approx(float(expected[smooth]), rel=1e-5, abs=1e-7)
    out["loss_objective"].backward()
    expected[smooth].backward()
    pairs = [(p.grad, q.grad) for p, q in zip(pol.model.parameters(), twin.parameters()) if q.grad is not None]
    assert pairs and any(float(g.abs().sum()) > 0 for _, g in pairs)
    for g, h in pairs:  # the same gradient as rl_games' loss
        torch.testing.assert_close(g, h, rtol=1e-4, atol=1e-6)


def test_smooth_clamp_runs_from_lo_to_hi_through_the_middle_with_slope_one():
    from eama.algo.ppo import smooth_clamp

    x = torch.tensor([1.0, -100.0, 100.0], requires_grad=True)
    y = smooth_clamp(x, 0.8, 1.2)
    torch.testing.assert_close(y.detach(), torch.tensor([1.0, 0.8, 1.2]))
    y[0].backward()
    assert float(x.grad[0]) == pytest.approx(1.0)  # 4 x sigmoid'(0) = 1: the identity's slope at r = 1
