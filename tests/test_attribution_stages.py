"""Stages 1-3 on a small MAT against completeness, captum and hand computations (float64)."""
import math

import pytest
import torch
from captum.attr import IntegratedGradients

from eama.attribution.paths import SlerpPath
from eama.attribution.stages import (
    Stage1Result,
    action_logit_mask,
    deletion_check,
    deletion_sets,
    stage1,
    stage1_forward,
    stage2,
    stage3,
    top_dims,
)
from eama.attribution.synthetic import perturbed_copy, synthetic_observations
from eama.models.mat import MultiAgentTransformer

N_AG, OBS, ACT, D = 3, 14, 2, 8
QUAT = [(3, 4, 5, 6), (9, 10, 11, 12)]


class _WrongSlerp(SlerpPath):
    def __call__(self, x, x0, alpha):
        g, _ = super().__call__(x, x0, alpha)
        return g, (x - x0).expand_as(g).clone()


@pytest.fixture(scope="module")
def models():
    torch.manual_seed(0)
    init = MultiAgentTransformer(OBS, ACT, N_AG, d_model=D, n_heads=2).double()
    trained = perturbed_copy(init, gain=0.8, seed=3)
    with torch.no_grad():
        trained.obs_norm.update(torch.randn(64, OBS, dtype=torch.float64) * 2 + 0.5)
    init.obs_norm.load_state_dict(trained.obs_norm.state_dict())
    return trained, init


@pytest.fixture(scope="module")
def data():
    return synthetic_observations(4, N_AG, OBS, quat_groups=QUAT, seed=1, dtype=torch.float64)


def test_init_baseline_logits_are_tiny(models, data):
    s1 = stage1(models[0], models[1], data[0], steps=2)
    assert s1.baseline_logits.abs().max() < 1e-2 < s1.logits.abs().max()


def test_stage1_completeness_orders(models, data):
    trained, init = models
    obs = data[0]

    def err(rule, S):
        s1 = stage1(trained, init, obs, steps=S, rule=rule)
        return float((s1.attr.sum((-1, -2, -3)) - s1.gap).abs().max()), s1

    e10, s1 = err("riemann_right", 10)
    e20, _ = err("riemann_right", 20)
    e40, _ = err("riemann_right", 40)
    assert 1.7 < e10 / e20 < 2.3 and 1.7 < e20 / e40 < 2.3  # O(1/S)
    assert err("gausslegendre", 16)[0] < 1e-10
    assert s1.gap.abs().max() > 1e-3


def _with_block0_attention(model, weights_of):
    """A copy of `model` whose encoder block-0 attention uses softmax(weights_of()) written out here
    (v, out projections of `model`), bypassing the model's logits_override path entirely."""
    import copy
    hybrid = copy.deepcopy(model)
    att = hybrid.encoder.blocks[0].attn

    def forward(query_in, kv_in, logits_override=None):
        assert logits_override is None
        v = att.v_proj(kv_in).unflatten(-1, (att.n_heads, att.d_k)).transpose(-2, -3)
        w = weights_of()
        out = (torch.softmax(w, dim=-1) @ v).transpose(-2, -3).flatten(-2)
        return att.out_proj(out), w, None, None

    att.forward = forward
    return hybrid


def test_stage1_gap_against_an_independent_forward(models, data):
    """gap = a(obs) of the trained net - a(obs) of the trained net whose block-0 attention weights are
    softmax of the logits of a separately rebuilt init network (plain forward, no override)."""
    trained, init = models
    obs = data[0]
    s1 = stage1(trained, init, obs, steps=4)
    fresh = MultiAgentTransformer(**init.model_kwargs()).double()
    fresh.load_state_dict(init.state_dict())
    with torch.no_grad():
        w0 = fresh.encode(obs).logits
        w = trained.encode(obs).logits
        a = trained.deterministic_actions(obs)
        # the hand-written attention reproduces the trained net with its own logits ...
        torch.testing.assert_close(_with_block0_attention(trained, lambda: w).deterministic_actions(obs), a,
                                   rtol=1e-12, atol=1e-13)
        a0 = _with_block0_attention(trained, lambda: w0).deterministic_actions(obs)
    torch.testing.assert_close(s1.gap, a - a0, rtol=1e-10, atol=1e-12)
    assert (a - a0).abs().max() > 1e-3


def test_stage1_agrees_with_captum(models, data):
    trained, init = models
    obs = data[0]
    S = 12
    s1 = stage1(trained, init, obs, steps=S, chunk_size=10)
    w, w0 = s1.logits, s1.baseline_logits
    ig = IntegratedGradients(stage1_forward(trained))
    for o in (0, 3, 5):  # (agent, action dim) = divmod(o, ACT)
        ref = ig.attribute(w, baselines=w0, target=o, additional_forward_args=(obs,), n_steps=S,
                           method="riemann_right")
        torch.testing.assert_close(s1.attr[:, o // ACT, o % ACT], ref, rtol=1e-6, atol=1e-12)


def test_stage1_chunk_and_order_independent(models, data):
    trained, init = models
    obs = data[0]
    full = stage1(trained, init, obs, steps=6, chunk_size=None).attr
    torch.testing.assert_close(stage1(trained, init, obs, steps=6, chunk_size=5).attr, full, rtol=1e-12, atol=1e-14)
    perm = torch.tensor([2, 0, 3, 1])
    torch.testing.assert_close(stage1(trained, init, obs[perm], steps=6, chunk_size=7).attr, full[perm],
                               rtol=1e-12, atol=1e-14)
    o2 = obs.clone()
    o2[2] += torch.randn(N_AG, OBS, dtype=torch.float64)  # another env changes: no leakage into the rest
    other = stage1(trained, init, o2, steps=6, chunk_size=5).attr
    keep = torch.arange(4) != 2
    torch.testing.assert_close(other[keep], full[keep], rtol=1e-12, atol=1e-14)
    assert (other[2] - full[2]).abs().max() > 1e-6


def test_stage2_sums_to_logits(models, data):
    trained = models[0]
    c = stage2(trained, data[0])
    enc = trained.encode(data[0])
    torch.testing.assert_close(c.sum(-1), enc.logits, rtol=1e-12, atol=1e-13)
    # one entry by hand: head 1, i=2, j=0, dim 3
    q, k = enc.q.detach(), enc.k.detach()
    assert math.isclose(float(c[1, 1, 2, 0, 3]), float(q[1, 1, 2, 3] * k[1, 1, 0, 3] / math.sqrt(4)),
                        rel_tol=1e-12)
    cm = torch.tensor([[0.1, -0.9, 0.5]])
    assert top_dims(cm, 2, "abs").tolist() == [[1, 2]] and top_dims(cm, 2, "signed").tolist() == [[2, 0]]


def test_stage3_completeness_with_slerp(models, data):
    trained = models[0]
    obs, base = data

    def err(rule, S, quat=QUAT):
        r = stage3(trained, obs, base, quat_groups=quat, steps=S, rule=rule, reduce="none")
        return float((r.via_q.sum(-1) + r.via_k.sum(-1) - r.gap).abs().max()), r

    e10, r = err("riemann_right", 10)
    e20, _ = err("riemann_right", 20)
    assert 1.7 < e10 / e20 < 2.3
    g32, _ = err("gausslegendre", 32)
    g, r = err("gausslegendre", 48)
    assert g < 1e-7 and g < 1e-2 * g32 and r.gap.abs().max() > 1e-2
    # summed over dims and observation features: the change of w_ij
    total = (r.via_q + r.via_k).sum((-1, -2))
    dw = trained.encode(obs).logits - trained.encode(base).logits
    torch.testing.assert_close(total, dw.detach(), rtol=1e-8, atol=1e-9)


def test_stage3_wrong_quaternion_multiplier_fails(models, data, monkeypatch):
    import eama.attribution.stages as st
    trained = models[0]
    obs, base = data
    monkeypatch.setattr(st, "SlerpPath", _WrongSlerp)
    errs = []
    for S in (24, 48):
        r = st.stage3(trained, obs, base, quat_groups=QUAT, steps=S, rule="gausslegendre", reduce="none")
        errs.append(float((r.via_q.sum(-1) + r.via_k.sum(-1) - r.gap).abs().max()))
    assert errs[0] > 1e-3 and errs[1] > 0.5 * errs[0]  # a bias that never shrinks


def test_stage3_agrees_with_captum_linear(models, data):
    trained = models[0]
    obs, base = data
    S = 8
    r = stage3(trained, obs, base, quat_groups=None, steps=S, chunk_size=9, reduce="none")

    def c_flat(o):
        enc = trained.encode(o)
        return (enc.q.unsqueeze(-2) * enc.k.unsqueeze(-3) / math.sqrt(trained.d_k)).flatten(1)

    ig = IntegratedGradients(c_flat)
    shape = r.via_q.shape[1:5]  # h, i, j, dk
    for t in (0, 17, 50, 71):
        hh, i, j, d = torch.unravel_index(torch.tensor(t), shape)
        ref = ig.attribute(obs, baselines=base, target=t, n_steps=S, method="riemann_right")  # [N, n, F]
        ours = torch.zeros_like(ref)
        ours[:, i] += r.via_q[:, hh, i, j, d]
        ours[:, j] += r.via_k[:, hh, i, j, d]
        torch.testing.assert_close(ours, ref, rtol=1e-6, atol=1e-12)


def test_stage3_terms_land_on_the_right_agent(models, data):
    trained = models[0]
    obs, base = data
    base = obs.clone()
    base[:, 1] = data[1][:, 1]  # only agent 1 moves along the path
    r = stage3(trained, obs, base, quat_groups=QUAT, steps=4, reduce="none")
    others = [0, 2]
    assert r.via_q[:, :, others].abs().max() == 0  # q_i for i != 1 is constant
    assert r.via_k[:, :, :, others].abs().max() == 0
    assert r.via_q[:, :, 1].abs().max() > 1e-4 and r.via_k[:, :, :, 1].abs().max() > 1e-4


def test_stage3_reduce_chunk_order(models, data):
    trained = models[0]
    obs, base = data
    per = stage3(trained, obs, base, quat_groups=QUAT, steps=5, chunk_size=3, reduce="none")
    mean = stage3(trained, obs, base, quat_groups=QUAT, steps=5, chunk_size=None, reduce="mean")
    torch.testing.assert_close(mean.via_q, per.via_q.mean(0), rtol=1e-12, atol=1e-14)
    torch.testing.assert_close(mean.via_k, per.via_k.mean(0), rtol=1e-12, atol=1e-14)
    # weighted by query-agent masks: row i averages only the samples where agent i counts
    mask = torch.tensor([[1, 0, 1], [1, 1, 0], [0, 1, 1], [1, 1, 1]], dtype=torch.float64)
    wm = stage3(trained, obs, base, quat_groups=QUAT, steps=5, chunk_size=4, reduce="mean", query_weight=mask)
    for i in range(3):
        keep = mask[:, i].bool()
        torch.testing.assert_close(wm.via_q[:, i], per.via_q[keep][:, :, i].mean(0), rtol=1e-12, atol=1e-14)
        torch.testing.assert_close(wm.via_k[:, i], per.via_k[keep][:, :, i].mean(0), rtol=1e-12, atol=1e-14)
    perm = torch.tensor([3, 1, 0, 2])
    p2 = stage3(trained, obs[perm], base[perm], quat_groups=QUAT, steps=5, chunk_size=7, reduce="none")
    torch.testing.assert_close(p2.via_q, per.via_q[perm], rtol=1e-12, atol=1e-14)
    # no leakage: changing sample 0 leaves sample 1's attributions unchanged
    o2 = obs.clone()
    o2[0] += 0.5
    p3 = stage3(trained, o2, base, quat_groups=QUAT, steps=5, chunk_size=6, reduce="none")
    torch.testing.assert_close(p3.via_q[1:], per.via_q[1:], rtol=1e-12, atol=1e-14)
    assert (p3.via_q[0] - per.via_q[0]).abs().max() > 1e-6


def _top1_change_by_hand(trained, s1, obs, agent):
    """Per-sample action change of `agent` when its most attributed logit is set to the baseline."""
    B = s1.logits.shape[0]
    L = s1.logits[0].numel()
    imp = s1.attr[:, agent].abs().sum(1).reshape(B, L)
    ws = s1.logits.clone().reshape(B, L)
    idx = imp.argmax(1)
    ws[torch.arange(B), idx] = s1.baseline_logits.reshape(B, L)[torch.arange(B), idx]
    with torch.no_grad():
        return (trained.deterministic_actions(obs, ws.reshape(s1.logits.shape))[:, agent]
                - trained.deterministic_actions(obs)[:, agent]).norm(dim=-1)


def _change_by_hand(model, obs, logits, baseline_logits, mask, agent):
    """Per-sample L2 change of `agent`'s action when the logits under `mask` (broadcast to the
    logits' shape) take their baseline values."""
    ws = torch.where(mask.expand_as(logits), baseline_logits, logits)
    with torch.no_grad():
        return (model.deterministic_actions(obs, ws)[:, agent]
                - model.deterministic_actions(obs, logits)[:, agent]).norm(dim=-1)


def test_deletion_check(models, data):
    trained, init = models
    obs = data[0]
    s1 = stage1(trained, init, obs, steps=8)
    L = s1.logits[0].numel()
    h = trained.n_heads
    for agent in range(N_AG):
        E = h * N_AG * (agent + 1)  # rows 0..agent, every key, every head
        res = deletion_check(trained, s1, obs, k=E, n_random=2)["per_agent"][agent]
        assert res["eligible"] == E and res["random_pool"] == 0
        # replacing every logit the agent can depend on == replacing all L of them (by hand)
        every = _change_by_hand(trained, obs, s1.logits, s1.baseline_logits, torch.ones(1, dtype=torch.bool), agent)
        assert math.isclose(res["top_k_change"], float(every.mean()), rel_tol=1e-10)
        assert math.isnan(res["random_k_change"]) and math.isnan(res["frac_top_beats_random"])  # nothing left to draw
    res = deletion_check(trained, s1, obs, k=1, n_random=3)
    # top-1 by hand for agent 0
    ch = _top1_change_by_hand(trained, s1, obs, agent=0).mean()
    assert math.isclose(res["per_agent"][0]["top_k_change"], float(ch), rel_tol=1e-10)
    with pytest.raises(ValueError, match="k must be an integer in"):
        deletion_check(trained, s1, obs, k=L + 1)
    with pytest.raises(ValueError, match="n_random must be an integer >= 1, got 0"):
        deletion_check(trained, s1, obs, k=1, n_random=0)


def test_action_ignores_logits_of_later_rows(models, data):
    """The causality the deletion check's random baseline relies on, checked directly: agent a's
    action is exactly unchanged when only logits of rows i > a (query agents after a) are replaced,
    by anything, and changes when a row <= a is; its Stage-1 IG on rows > a is exactly 0."""
    trained, init = models
    obs = data[0]
    s1 = stage1(trained, init, obs, steps=4)
    w = s1.logits
    g = torch.Generator().manual_seed(5)
    junk = torch.randn(w.shape, generator=g, dtype=w.dtype) * 3
    with torch.no_grad():
        a_full = trained.deterministic_actions(obs, w)
        for agent in range(N_AG):
            later = torch.zeros(w.shape[1:], dtype=torch.bool)
            later[:, agent + 1:] = True
            assert torch.equal(action_logit_mask(trained, agent), ~later)
            moved = trained.deterministic_actions(obs, torch.where(later, junk, w))
            assert torch.equal(moved[:, agent], a_full[:, agent])  # bit for bit
            assert not s1.attr[:, agent][..., agent + 1:, :].any()  # exactly zero IG on rows > agent
            for i in range(agent + 1):  # every row <= agent matters
                row = torch.zeros(w.shape[1:], dtype=torch.bool)
                row[:, i] = True
                d = trained.deterministic_actions(obs, torch.where(row, junk, w))[:, agent] - a_full[:, agent]
                assert d.norm(dim=-1).min() > 1e-8
    # two encoder blocks mix all rows: every logit can move every action, and the mask says so
    torch.manual_seed(2)
    deep = perturbed_copy(MultiAgentTransformer(OBS, ACT, N_AG, d_model=D, n_blocks=2).double(), gain=0.8, seed=4)
    with torch.no_grad():
        wd = deep.encode(obs).logits
        later = torch.zeros(wd.shape[1:], dtype=torch.bool)
        later[:, 1:] = True
        moved = deep.deterministic_actions(obs, torch.where(later, junk[:, :1].expand_as(wd), wd))
        assert (moved[:, 0] - deep.deterministic_actions(obs, wd)[:, 0]).norm(dim=-1).min() > 1e-8
    assert bool(action_logit_mask(deep, 0).all())


def test_deletion_sets_only_hold_logits_that_can_move_the_action(models, data):
    """Every random draw for agent a lies in rows i <= a (agent 0: row 0 only), has exactly k
    logits, never overlaps the top-k, and over many draws covers every eligible non-top logit;
    the top-k lie in rows <= a too, even if (hand-made) attributions elsewhere were larger."""
    trained, init = models
    obs = data[0]
    s1 = stage1(trained, init, obs, steps=4)
    N, h = obs.shape[0], trained.n_heads
    shape = (N, h, N_AG, N_AG)
    g = torch.Generator().manual_seed(0)
    for k in (1, 2, 3):
        for agent in range(N_AG):
            sets = deletion_sets(trained, s1, agent, k, 64, g)
            rows_ok = torch.zeros(h, N_AG, N_AG, dtype=torch.bool)
            rows_ok[:, :agent + 1] = True
            assert torch.equal(sets.eligible, rows_ok.flatten())
            assert sets.top.sum(1).eq(k).all() and not (sets.top & ~rows_ok.flatten()).any()
            assert sets.random.sum(-1).eq(k).all()
            assert not (sets.random.reshape(64, *shape)[..., agent + 1:, :]).any()  # no row > agent, ever
            assert not (sets.random & sets.top).any()
            assert torch.equal(sets.random.any(0), rows_ok.flatten() & ~sets.top)  # every candidate gets drawn
    # hand-made attributions that (impossibly) favour row 2 for agent 0: the top-1 still comes from row 0
    fake = s1.attr.clone()
    fake[:, 0, :, :, 2, :] = 100.0
    sets = deletion_sets(trained, Stage1Result(fake, s1.logits, s1.baseline_logits, s1.gap), 0, 1, 4, g)
    top = sets.top.reshape(shape)
    assert top[:, :, 0].sum() == N and not top[:, :, 1:].any()


def test_deletion_random_baseline_by_hand():
    """2 agents, 1 head: agent 0's action depends on w_11 and w_12 only, so with k = 1 the random
    logit is always the one of the two that is not the top-1: random_k_change is that logit's change,
    exactly (sampling among all 4 logits would mix in w_21, w_22, whose change is exactly 0).
    Agent 1 (4 eligible logits, k = 2) has exactly one random pair (the complement of its top-2)."""
    torch.manual_seed(1)
    init = MultiAgentTransformer(OBS, ACT, 2, d_model=D).double()
    trained = perturbed_copy(init, gain=0.8, seed=7)
    obs = synthetic_observations(6, 2, OBS, seed=2, dtype=torch.float64)[0]
    s1 = stage1(trained, init, obs, steps=8)
    w, w0 = s1.logits, s1.baseline_logits
    for agent, k in ((0, 1), (1, 2)):
        res = deletion_check(trained, s1, obs, k=k, n_random=5, seed=3)["per_agent"][agent]
        imp = s1.attr[:, agent].abs().sum(1)[:, 0]  # [N, i, j]
        rows = imp[:, :agent + 1].reshape(6, -1)
        top_idx = rows.topk(k, dim=1).indices
        top = torch.zeros_like(rows, dtype=torch.bool).scatter_(1, top_idx, True)
        other = ~top
        pad = torch.zeros(6, (1 - agent) * 2, dtype=torch.bool)  # rows > agent: never replaced
        as_mask = lambda m: torch.cat([m, pad], 1).reshape(6, 1, 2, 2)  # noqa: E731
        c_top = _change_by_hand(trained, obs, w, w0, as_mask(top), agent)
        c_other = _change_by_hand(trained, obs, w, w0, as_mask(other), agent)
        assert res["eligible"] == 2 * (agent + 1) and res["random_pool"] == k
        assert math.isclose(res["top_k_change"], float(c_top.mean()), rel_tol=1e-10)
        assert math.isclose(res["random_k_change"], float(c_other.mean()), rel_tol=1e-10)
        assert math.isclose(res["frac_top_beats_random"], float((c_top > c_other).double().mean()), rel_tol=1e-12)
        assert c_other.min() > 0  # a random draw never lands on a logit with no effect


def test_deletion_check_nan_when_too_few_candidates(models, data):
    """1 head, 3 agents: agent 0 has 3 eligible logits, so k = 2 leaves 1 for a random pair: NaN,
    while agents 1 (6) and 2 (9) still draw."""
    torch.manual_seed(0)
    init = MultiAgentTransformer(OBS, ACT, N_AG, d_model=D).double()
    trained = perturbed_copy(init, gain=0.8, seed=3)
    obs = data[0]
    s1 = stage1(trained, init, obs, steps=4)
    res = deletion_check(trained, s1, obs, k=2, n_random=2)["per_agent"]
    assert [a["eligible"] for a in res] == [3, 6, 9] and [a["random_pool"] for a in res] == [1, 4, 7]
    assert math.isfinite(res[0]["top_k_change"]) and math.isnan(res[0]["random_k_change"])
    assert all(math.isfinite(a["random_k_change"]) and math.isfinite(a["frac_top_beats_random"]) for a in res[1:])


def test_deletion_check_leaves_out_dead_agents(models, data):
    trained, init = models
    obs = data[0]
    s1 = stage1(trained, init, obs, steps=8)
    alive = torch.ones(4, N_AG, dtype=torch.bool)
    alive[[0, 2], 1] = False  # agent 1 eliminated in samples 0 and 2
    res = deletion_check(trained, s1, obs, k=1, n_random=2, alive=alive)
    # agent 1's top-1 change by hand, over its alive samples 1 and 3 only
    ch = _top1_change_by_hand(trained, s1, obs, agent=1)
    a1 = res["per_agent"][1]
    assert a1["count"] == 2 and res["per_agent"][0]["count"] == 4
    assert math.isclose(a1["top_k_change"], float(ch[[1, 3]].mean()), rel_tol=1e-10)
    assert not math.isclose(a1["top_k_change"], float(ch.mean()), rel_tol=1e-6)


def test_bad_obs_named(models):
    with pytest.raises(ValueError, match=r"obs must be \[N, n_agents=3, obs_dim=14\]"):
        stage2(models[0], torch.zeros(2, 2, OBS, dtype=torch.float64))
    with pytest.raises(ValueError, match="reduce"):
        stage3(models[0], torch.zeros(1, 3, OBS, dtype=torch.float64), torch.zeros(1, 3, OBS, dtype=torch.float64),
               reduce="max")
