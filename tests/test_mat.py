import math

import pytest
import torch
import torch.nn.functional as F

from eama.models.mat import MultiAgentTransformer
from eama.storage.checkpoint import FORMAT, CheckpointError, mat_checkpoint, mat_from_checkpoint

OBS, ACT = 11, 3


@pytest.fixture
def model(tiny_mat):
    """model(n, seed=0, **options): the module's tiny MAT (OBS x ACT, d_model 16)."""
    return lambda n, seed=0, **kw: tiny_mat(OBS, ACT, n, seed=seed, **kw)


def _scale_up(model, gain=1.0, seed=1):
    """Re-initialise every weight with a large orthogonal gain (a 'trained-like' network)."""
    torch.manual_seed(seed)
    with torch.no_grad():
        for name, p in model.named_parameters():
            if p.dim() == 2:
                torch.nn.init.orthogonal_(p, gain=gain)
            elif name.endswith("bias"):
                p.normal_(0, 0.1)
    return model


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_shapes(model, n):
    m = model(n, n_heads=2)
    obs = torch.randn(2, 3, n, OBS)
    a, lp, v = m.act(obs)
    assert a.shape == (2, 3, n, ACT) and lp.shape == (2, 3, n) and v.shape == (2, 3, n, 1)
    d, v2 = m.dist(obs, a)
    assert d.batch_shape == (2, 3, n) and d.event_shape == (ACT,) and v2.shape == (2, 3, n, 1)
    enc = m.encode(obs)
    assert enc.rep.shape == (2, 3, n, 16) and enc.logits.shape == (2, 3, 2, n, n)
    assert enc.q.shape == enc.k.shape == (2, 3, 2, n, 8)
    assert m.deterministic_actions(obs).shape == (2, 3, n, ACT)
    assert m.std.shape == (ACT,)
    # no leading batch dim at all
    assert m.act(obs[0, 0])[0].shape == (n, ACT)


@pytest.mark.parametrize("n", [1, 3, 5])
def test_teacher_forced_log_prob_equals_autoregressive(model, n):
    m = _scale_up(model(n))
    obs = torch.randn(7, n, OBS)
    with torch.no_grad():
        a, lp, v = m.act(obs)
        d, v2 = m.dist(obs, a)
    assert torch.equal(d.log_prob(a), lp)
    assert torch.equal(v, v2)
    # the log-prob is the Gaussian density computed by hand from the teacher-forced mean
    mean, std = d.base_dist.loc, m.std
    by_hand = (-((a - mean) ** 2) / (2 * std**2) - torch.log(std) - 0.5 * math.log(2 * math.pi)).sum(-1)
    torch.testing.assert_close(lp, by_hand)


def test_deterministic_act_is_the_mean_chain(model):
    m = _scale_up(model(4))
    obs = torch.randn(5, 4, OBS)
    with torch.no_grad():
        a, _, _ = m.act(obs, deterministic=True)
        d, _ = m.dist(obs, a)
    assert torch.equal(a, m.deterministic_actions(obs).detach())
    # feeding the means forward teacher-forced reproduces them
    assert torch.equal(d.mean, a)


@pytest.mark.parametrize("k", [0, 1, 2])
def test_decoder_causality(model, k):
    n = 4
    m = _scale_up(model(n))
    obs = torch.randn(6, n, OBS)
    a = torch.randn(6, n, ACT)
    b = a.clone()
    b[:, k] += 1.0
    with torch.no_grad():
        ma = m.dist(obs, a)[0].mean
        mb = m.dist(obs, b)[0].mean
    assert torch.equal(ma[:, : k + 1], mb[:, : k + 1])  # agents <= k unaffected
    assert (ma[:, k + 1] - mb[:, k + 1]).abs().max() > 1e-3  # agent k+1 sees the change


def test_encoder_permutation_equivariance(model):
    n = 5
    m = _scale_up(model(n))
    obs = torch.randn(3, n, OBS)
    perm = torch.tensor([3, 0, 4, 2, 1])
    with torch.no_grad():
        e = m.encode(obs)
        ep = m.encode(obs[:, perm])
    torch.testing.assert_close(ep.rep, e.rep[:, perm], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(ep.value, e.value[:, perm], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(ep.logits, e.logits[..., perm, :][..., perm], rtol=1e-5, atol=1e-5)
    # and the attention really mixes agents: rep_0 changes when only agent 1's obs changes
    obs2 = obs.clone()
    obs2[:, 1] += torch.randn(OBS)  # not a constant shift: the embedding LayerNorm removes those
    with torch.no_grad():
        assert (m.encode(obs2).rep[:, 0] - e.rep[:, 0]).abs().max() > 1e-3


def test_logits_match_hand_computation(model):
    n, h = 3, 2
    m = _scale_up(model(n, n_heads=h))
    with torch.no_grad():
        m.obs_norm.update(torch.randn(100, OBS) * 3 + 1)
    obs = torch.randn(4, n, OBS, dtype=torch.float64)
    m = m.double()
    emb_ln, emb_lin = m.encoder.embed[0], m.encoder.embed[1]
    with torch.no_grad():
        z = (obs - m.obs_norm.mean) / torch.sqrt(m.obs_norm.var + m.obs_norm.eps)
        z = F.layer_norm(z, (OBS,), emb_ln.weight, emb_ln.bias, emb_ln.eps)
        x = F.gelu(z @ emb_lin.weight.T + emb_lin.bias)
        x = F.layer_norm(x, (16,), m.encoder.ln.weight, m.encoder.ln.bias, m.encoder.ln.eps)
        att = m.encoder.blocks[0].attn
        q = (x @ att.q_proj.weight.T + att.q_proj.bias).reshape(4, n, h, 8)
        k = (x @ att.k_proj.weight.T + att.k_proj.bias).reshape(4, n, h, 8)
        by_hand = torch.einsum("bihd,bjhd->bhij", q, k) / math.sqrt(8)
        enc = m.encode(obs)
    torch.testing.assert_close(enc.logits, by_hand, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(enc.q, q.transpose(1, 2), rtol=1e-12, atol=1e-12)


def test_init_logits_are_tiny():
    m = MultiAgentTransformer(156, 8, 3)  # paper size
    obs = torch.randn(256, 3, 156) * 2
    with torch.no_grad():
        init = m.encode(obs).logits.abs()
        att = m.encoder.blocks[0].attn
        for lin in (att.q_proj, att.k_proj):
            torch.nn.init.orthogonal_(lin.weight, gain=1.0)  # what a gain-1 init would give
        big = m.encode(obs).logits.abs()
    # A logit is q.k / sqrt(d) with q and k both from gain-0.01 projections, so it is 0.01^2 = 1e-4
    # times what gain-1 projections of the same input give; the bounds leave a factor 10 of margin.
    assert init.max() < 2e-3 and 1e-6 < init.mean() < 1e-3  # ~1e-4 scale
    assert big.mean() > 0.1 and init.mean() < 1e-3 * big.mean()


def test_logits_override(model):
    n = 3
    m = _scale_up(model(n))
    obs = torch.randn(5, n, OBS)
    enc = m.encode(obs)
    same = m.encode(obs, logits_override=enc.logits)
    assert torch.equal(same.rep, enc.rep)
    w = enc.logits.detach().clone().requires_grad_(True)
    a = m.deterministic_actions(obs, logits_override=w)
    assert not torch.allclose(a, m.deterministic_actions(obs, logits_override=torch.zeros_like(w)))
    a[:, 2].sum().backward()
    assert w.grad.abs().max() > 0
    with pytest.raises(ValueError, match="logits_override"):
        m.encode(obs, logits_override=torch.zeros(5, 1, n, n + 1))


def test_override_applies_to_block_zero_only_with_two_blocks(model):
    n = 3
    m = _scale_up(model(n, n_blocks=2))
    obs = torch.randn(4, n, OBS)
    enc = m.encode(obs)
    # replacing block 0's logits by those block 0 computes is the identity; other blocks untouched
    torch.testing.assert_close(m.encode(obs, enc.logits).rep, enc.rep, rtol=0, atol=0)
    # the reported logits are block 0's: q.k of block 0 on the embedding
    att = m.encoder.blocks[0].attn
    x = m.attention_input(obs)
    q, k = att.split_heads(att.q_proj(x)), att.split_heads(att.k_proj(x))
    torch.testing.assert_close(enc.logits, q @ k.transpose(-1, -2) / math.sqrt(m.d_k))


def test_bad_inputs_are_named(model):
    m = model(3)
    with pytest.raises(ValueError, match=r"obs must be \[\*B, n_agents=3, 11\]"):
        m.encode(torch.randn(2, 4, OBS))
    with pytest.raises(ValueError, match="actions"):
        m.dist(torch.randn(2, 3, OBS), torch.randn(2, 3, ACT + 1))
    with pytest.raises(ValueError, match="divisible"):
        MultiAgentTransformer(OBS, ACT, 3, d_model=10, n_heads=3)
    with pytest.raises(ValueError, match="n_agents"):
        MultiAgentTransformer(OBS, ACT, 0)


def test_checkpoint_round_trip(model, tmp_path):
    init = model(3, seed=0)
    trained = _scale_up(model(3, seed=0))
    with torch.no_grad():
        trained.obs_norm.update(torch.randn(50, OBS))
    ckpt = mat_checkpoint(trained, init, "3a2b", 3, 2, team="ants",
                          other_teams={"bugs": {"arch": "mlp", "model_kwargs": {}, "model_state": {},
                                                "init_model_state": {}}})
    path = tmp_path / "c.pt"
    torch.save(ckpt, path)
    t2, i2 = mat_from_checkpoint(path, "ants")
    obs = torch.randn(2, 3, OBS)
    with torch.no_grad():
        assert torch.equal(t2.encode(obs).logits, trained.encode(obs).logits)
        assert torch.equal(i2.encoder.blocks[0].attn.q_proj.weight, init.encoder.blocks[0].attn.q_proj.weight)
    assert torch.equal(i2.obs_norm.mean, trained.obs_norm.mean)  # shared data statistic
    with pytest.raises(ValueError, match="arch 'mlp'.*needs arch 'mat'"):
        mat_from_checkpoint(ckpt, "bugs")
    with pytest.raises(CheckpointError, match="has no team 'spiders'; it holds"):
        mat_from_checkpoint(ckpt, "spiders")
    with pytest.raises(CheckpointError, match="expected 'eama-checkpoint-v1'"):
        mat_from_checkpoint({"format": "other"}, "ants")
    # the project loader's errors (eama.storage.checkpoint.load_checkpoint), not a bare torch.load
    with pytest.raises(CheckpointError, match="does not exist"):
        mat_from_checkpoint(tmp_path / "nothing.pt", "ants")
    (tmp_path / "bad.pt").write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="corrupt or not a torch file"):
        mat_from_checkpoint(tmp_path / "bad.pt", "ants")
    # a run folder resolves to its checkpoints/last.pt
    (tmp_path / "run" / "checkpoints").mkdir(parents=True)
    torch.save(ckpt, tmp_path / "run" / "checkpoints" / "last.pt")
    t3, _ = mat_from_checkpoint(tmp_path / "run", "ants")
    assert torch.equal(t3.encoder.blocks[0].attn.q_proj.weight, trained.encoder.blocks[0].attn.q_proj.weight)
    assert ckpt["format"] == FORMAT  # mat_checkpoint writes the project format
