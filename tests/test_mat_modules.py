"""MAT's encoder and decoder as TensorDictModules (eama/models/mat_modules.py) compute what the model
computed before they were split out, bit for bit: checked against a second, functional implementation
of the model as it was first written (one nn.Module, weights named as checkpoints name them), on
fresh weights, on committed checkpoints written before the split and on a resumable one from git history."""
import math
import subprocess
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.envs.utils import ExplorationType, set_exploration_type

from eama.models import make_team_policy
from eama.storage.checkpoint import load_checkpoint, team_model

ROOT = Path(__file__).resolve().parent.parent
# The committed runs' checkpoints, all written before the encoder and decoder were split out.
OLD_CHECKPOINTS = sorted(str(p.relative_to(ROOT)) for d in ("results", "experiments")
                         for p in (ROOT / d).glob("**/checkpoints/last.pt"))
# A resumable one (optimiser states included) from before the split, in git history only: a revision-2
# run exported in flight at epoch 239 (its optimiser states left the tree with the run's end).
HISTORY_CHECKPOINT = ("6d0cb88", "experiments/laptop-r2/runs/3a2b/mat-cur_vs_mat-cur-s1/checkpoints/last.pt")


@pytest.fixture(scope="module")
def history_checkpoint(tmp_path_factory):
    """HISTORY_CHECKPOINT written out of git history; skipped where the clone has no such history."""
    commit, path = HISTORY_CHECKPOINT
    out = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:{path}"], capture_output=True)
    if out.returncode != 0:
        pytest.skip(f"git history without {commit}:{path} (a shallow clone or a copy without .git)")
    dest = tmp_path_factory.mktemp("history") / "last.pt"
    dest.write_bytes(out.stdout)
    return dest


# ------------------------------------------------------------------ the reference: MAT as first written
def _lin(sd, p, x):
    return F.linear(x, sd[f"{p}.weight"], sd[f"{p}.bias"])


def _ln(sd, p, x):
    return F.layer_norm(x, (x.shape[-1],), sd[f"{p}.weight"], sd[f"{p}.bias"], 1e-5)


def _attn(sd, p, q_in, kv_in, heads, causal):
    d_k = q_in.shape[-1] // heads
    split = lambda x: x.unflatten(-1, (heads, d_k)).transpose(-2, -3)  # noqa: E731
    q, k, v = split(_lin(sd, f"{p}.q_proj", q_in)), split(_lin(sd, f"{p}.k_proj", kv_in)), split(_lin(sd, f"{p}.v_proj", kv_in))
    w = q @ k.transpose(-1, -2) / math.sqrt(d_k)
    if causal:
        n = w.shape[-1]
        w = w.masked_fill(torch.ones(n, n, dtype=torch.bool).triu(1), float("-inf"))
    out = (torch.softmax(w, dim=-1) @ v).transpose(-2, -3).flatten(-2)
    return _lin(sd, f"{p}.out_proj", out)


def _mlp(sd, p, x):
    return _lin(sd, f"{p}.2", F.gelu(_lin(sd, f"{p}.0", x)))


def _head(sd, p, x):
    return _lin(sd, f"{p}.3", _ln(sd, f"{p}.2", F.gelu(_lin(sd, f"{p}.0", x))))


def ref_encode(sd, kw, obs):
    """(rep, value) of the pre-split model from its state dict `sd` (flat names) and model_kwargs `kw`."""
    x = (obs - sd["obs_norm.mean"]) / torch.sqrt(sd["obs_norm.var"] + 1e-5)
    x = _ln(sd, "enc_ln", F.gelu(_lin(sd, "obs_embed.1", _ln(sd, "obs_embed.0", x))))
    for b in range(kw["n_blocks"]):
        p = f"enc_blocks.{b}"
        x = _ln(sd, f"{p}.ln1", x + _attn(sd, f"{p}.attn", x, x, kw["n_heads"], causal=False))
        x = _ln(sd, f"{p}.ln2", x + _mlp(sd, f"{p}.mlp", x))
    return x, _head(sd, "value_head", x)


def ref_decode(sd, kw, rep, actions):
    x = torch.cat([torch.zeros_like(actions[..., :1, :]), actions[..., :-1, :]], dim=-2)
    x = _ln(sd, "dec_ln", F.gelu(_lin(sd, "act_embed.0", x)))
    for b in range(kw["n_blocks"]):
        p = f"dec_blocks.{b}"
        x = _ln(sd, f"{p}.ln1", x + _attn(sd, f"{p}.self_attn", x, x, kw["n_heads"], causal=True))
        x = _ln(sd, f"{p}.ln2", rep + _attn(sd, f"{p}.cross_attn", rep, x, kw["n_heads"], causal=True))
        x = _ln(sd, f"{p}.ln3", x + _mlp(sd, f"{p}.mlp", x))
    return _head(sd, "action_head", x)


def ref_act(sd, kw, obs, deterministic):
    """(action, log_prob, value): agent k's mean from the actions of agents < k, then its draw."""
    rep, value = ref_encode(sd, kw, obs)
    std = torch.sigmoid(sd["log_std"]) * 0.5
    n, act_dim = kw["n_agents"], kw["act_dim"]
    chosen, means = [], []
    pad = torch.zeros(*rep.shape[:-2], 1, act_dim)
    for k in range(n):
        mean_k = ref_decode(sd, kw, rep, torch.cat(chosen + [pad] * (n - k), dim=-2))[..., k, :]
        means.append(mean_k)
        chosen.append((mean_k if deterministic else mean_k + std * torch.randn_like(mean_k)).unsqueeze(-2))
    action, mean = torch.cat(chosen, dim=-2), torch.stack(means, dim=-2)
    return action, torch.distributions.Independent(torch.distributions.Normal(mean, std.expand_as(mean)), 1).log_prob(action), value


def _perturbed(pol, seed=0):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():  # trained-scale weights: at the 0.01-gain init attention and autoregression barely show
        for p in pol.model.parameters():
            p.add_(torch.randn(p.shape, generator=g) * 0.3)
        pol.model.obs_norm.update(torch.randn(64, pol.model.obs_dim, generator=g) * 2 + 1)
    return pol


def _check_against_reference(pol, sd, kw, obs):
    team = pol.team
    td = TensorDict({team: TensorDict({"observation": obs}, obs.shape[:-1])}, obs.shape[:-2])
    for deterministic in (False, True):
        torch.manual_seed(7)
        with set_exploration_type(ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM):
            out = pol.actor(td.clone())
        torch.manual_seed(7)
        action, log_prob, value = ref_act(sd, kw, obs, deterministic)
        assert torch.equal(out[team, "action"], action) and torch.equal(out[team, "action_log_prob"], log_prob)
        assert torch.equal(out[team, "state_value"], value)
    # The loss's view: one teacher-forced pass on the stored actions, its value handed to the critic.
    loss_td = out.clone()
    dist = pol.actor.get_dist(loss_td)
    rep, value = ref_encode(sd, kw, obs)
    mean = ref_decode(sd, kw, rep, out[team, "action"])
    ref = torch.distributions.Independent(torch.distributions.Normal(mean, (torch.sigmoid(sd["log_std"]) * 0.5).expand_as(mean)), 1)
    assert torch.equal(dist.log_prob(out[team, "action"]), ref.log_prob(out[team, "action"]))
    assert torch.equal(dist.entropy(), ref.entropy())
    assert torch.equal(pol.critic(loss_td)[team, "state_value"], value)  # the value get_dist computed
    assert torch.equal(pol.critic(td.clone())[team, "state_value"], value)  # no hand-over: its own encoder pass


@pytest.mark.parametrize("n,heads,blocks", [(1, 1, 1), (3, 2, 1), (4, 1, 2)])
def test_actor_and_critic_equal_the_unsplit_model(n, heads, blocks):
    kw = {"obs_dim": 9, "act_dim": 4, "n_agents": n, "d_model": 16, "n_heads": heads, "n_blocks": blocks, "d_ff": 32}
    pol = _perturbed(make_team_policy("mat", "bugs", kw, **{k: kw[k] for k in ("d_model", "n_heads", "n_blocks", "d_ff")}))
    obs = torch.randn(6, 2, n, 9, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        _check_against_reference(pol, pol.model.state_dict(), kw, obs)


@pytest.mark.parametrize("path", OLD_CHECKPOINTS)
def test_checkpoints_written_before_the_split_load_and_act_the_same(path):
    _check_old_checkpoint(ROOT / path)


def test_a_resumable_checkpoint_from_before_the_split_loads_its_optimiser_states(history_checkpoint):
    ck = load_checkpoint(history_checkpoint)
    assert all("optimizer_state" in ck["teams"][t] and ck["teams"][t]["arch"] == "mat" for t in ("ants", "bugs"))
    _check_old_checkpoint(history_checkpoint)


def _check_old_checkpoint(path: Path) -> None:
    from eama.algo.ppo import TeamPPO
    from eama.models.policy import team_modules
    from eama.schema.config import from_dict

    ck = load_checkpoint(path)
    for team in (t for t in ("ants", "bugs") if ck["teams"][t]["arch"] == "mat"):
        entry = ck["teams"][team]
        model, _ = team_model(ck, team)
        saved = entry["model_state"]
        now = model.state_dict()  # the checkpoint's own names, in its order
        assert list(now) == list(saved) and all(torch.equal(now[k], saved[k]) for k in saved)
        kw = entry["model_kwargs"]
        obs = torch.randn(5, kw["n_agents"], kw["obs_dim"], generator=torch.Generator().manual_seed(2)) * 2
        pol = make_team_policy("mat", team, kw, **{k: v for k, v in kw.items() if k not in ("obs_dim", "act_dim", "n_agents")})
        pol.model.load_state_dict(saved)
        with torch.no_grad():
            _check_against_reference(pol, saved, kw, obs)
            assert team_modules(model, team)[0](TensorDict({team: {"observation": obs}}, [5]))[team, "action"].shape == \
                (5, kw["n_agents"], kw["act_dim"])
        if "optimizer_state" in entry:  # a resumable one: the optimiser state follows the parameters by
            tr = TeamPPO(pol, from_dict(ck["config"]).algo)  # position, so each moment has its parameter's shape
            tr.load_state_dict(entry)
            moments = [tr.optimizer.state[p]["exp_avg"].shape for p in pol.model.parameters()]
            assert moments == [p.shape for p in pol.model.parameters()]


def test_some_committed_checkpoints_are_mat():
    """What the tests above read: MAT checkpoints in the tree (the resumable one comes from git history)."""
    entries = [load_checkpoint(ROOT / p)["teams"][t] for p in OLD_CHECKPOINTS for t in ("ants", "bugs")]
    assert sum(e["arch"] == "mat" for e in entries) >= 2


def test_the_actor_is_composed_of_the_encoder_and_decoder_modules():
    pol = make_team_policy("mat", "ants", {"obs_dim": 6, "act_dim": 3, "n_agents": 2}, d_model=8, d_ff=8)
    encoder, sampler = pol.actor.module
    assert isinstance(pol.actor, TensorDictSequential)
    assert isinstance(encoder, TensorDictModule) and encoder.module is pol.model.encoder
    assert encoder.in_keys == [("ants", "observation")]
    assert encoder.out_keys == [("ants", "encoding"), ("ants", "state_value")]
    assert sampler.in_keys == [("ants", "encoding")] and sampler.out_keys == [("ants", "action"), ("ants", "action_log_prob")]
    assert sampler.module.decoder is pol.model.decoder
    # the loss's pass: encoder, teacher-forced decoder (encoding, action) -> loc, scale (loc) -> scale
    modules = list(pol.actor.dist.module)
    assert [m.module for m in modules[:3]] == [pol.model.encoder, pol.model.decoder, pol.model.action_scale]
    assert modules[1].in_keys == [("ants", "encoding"), ("ants", "action")] and modules[1].out_keys == [("ants", "loc")]
    td = pol.actor(TensorDict({"ants": {"observation": torch.randn(4, 2, 6)}}, [4]))
    assert ("ants", "encoding") not in td.keys(True)  # not carried into the collected batch
    # One set of parameters: the actor's are the model's (the optimiser's); the critic's, its encoder's.
    assert {id(p) for p in pol.actor.parameters()} == {id(p) for p in pol.model.parameters()}
    assert {id(p) for p in pol.critic.parameters()} == {id(p) for p in pol.model.encoder.parameters()}
