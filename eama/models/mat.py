"""Multi-Agent Transformer (MAT) for continuous actions.

Encoder (`MATEncoder`): per-agent observation embedding, post-LN block(s) with UNMASKED
self-attention over agents, a value head per agent. Decoder (`MATDecoder`): embedded (shifted)
joint actions, causal self-attention, a causal attention whose queries are the encoder output and
whose keys/values are the decoder stream, an MLP, and the Gaussian head's mean; its std is
state-independent (`ActionScale`). `MultiAgentTransformer` holds the three and keeps the team-model
contract (eama/models/registry.py); eama.models.mat_modules composes them as TensorDictModules
into the actor and critic.

Attention is written by hand so the pre-softmax logits w_ij = q_i . k_j / sqrt(d_k) and the
q/k vectors of the first encoder block are reachable (and replaceable) for attribution.
There is no positional or agent-id embedding: the encoder is permutation-equivariant over agents.

Shapes: observations are [*B, n, obs_dim] (any number of leading batch dims), actions
[*B, n, act_dim], logits [*B, h, n, n], q/k [*B, h, n, d_k] with d_k = d_model / n_heads.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import torch
from torch import nn
from torch.distributions import Independent, Normal

from eama.models.normalization import RunningNorm
from eama.models.registry import register_model

# Orthogonal gains. Small gains on attention projections and output heads make the
# initial network's attention logits ~1e-4 (effectively uniform attention), which the
# Stage-1 attribution baseline relies on.
GAIN_SMALL = 0.01
GAIN_GELU = math.sqrt(2.0)


@dataclass
class MatOptions:
    """Options of arch "mat" (teams.<team>.mat.*); profile=authors sets obs_norm (conf/profile/authors.yaml)."""

    d_model: int = 64  # embedding width (paper: 64)
    n_heads: int = 1  # attention heads (paper: 1)
    n_blocks: int = 1  # encoder and decoder blocks (paper: 1)
    d_ff: int = 64  # feed-forward width: d_model, as the reference MAT (1x-wide MLP); 4x cheaper than 256
    std_init: float = 1.0  # initial raw log-std (std = sigmoid(log_std) * 0.5, about 0.37)
    obs_norm: bool = True  # standardise observations before the encoder; the public MAT feeds them raw (profile=authors: false)

    def validate(self, prefix: str) -> list[str]:
        errs = []
        if self.d_model % max(self.n_heads, 1) != 0:
            errs.append(f"{prefix}.d_model={self.d_model} not divisible by n_heads={self.n_heads}")
        if min(self.n_heads, self.n_blocks, self.d_model, self.d_ff) < 1:
            errs.append(f"{prefix}: d_model, n_heads, n_blocks and d_ff must be >= 1, got {self}")
        if not math.isfinite(self.std_init):
            errs.append(f"{prefix}.std_init must be finite (the raw log-std), got {self.std_init}")
        return errs


_D = MatOptions()


class MATEncoding(NamedTuple):
    rep: torch.Tensor  # [*B, n, d]
    value: torch.Tensor  # [*B, n, 1]
    logits: torch.Tensor  # [*B, h, n, n], pre-softmax logits of encoder block 0
    q: torch.Tensor  # [*B, h, n, d_k], block 0
    k: torch.Tensor  # [*B, h, n, d_k], block 0


def _init_linear(layer: nn.Linear, gain: float) -> nn.Linear:
    nn.init.orthogonal_(layer.weight, gain=gain)
    if layer.bias is not None:
        nn.init.zeros_(layer.bias)
    return layer


class Attention(nn.Module):
    """Multi-head scaled dot-product attention with explicit q, k, v projections.

    `forward(query_in, kv_in)` returns (output, logits, q, k). With `causal=True`, position i
    attends only to positions <= i (masked logits are set to -inf AFTER they are returned,
    so the returned logits are the raw q.k/sqrt(d_k)).
    """

    def __init__(self, d_model: int, n_heads: int, causal: bool) -> None:
        super().__init__()
        if d_model % n_heads != 0:
            raise ValueError(f"d_model={d_model} must be divisible by n_heads={n_heads}")
        self.n_heads = n_heads
        self.d_k = d_model // n_heads
        self.causal = causal
        self.q_proj = _init_linear(nn.Linear(d_model, d_model), GAIN_SMALL)
        self.k_proj = _init_linear(nn.Linear(d_model, d_model), GAIN_SMALL)
        self.v_proj = _init_linear(nn.Linear(d_model, d_model), GAIN_SMALL)
        self.out_proj = _init_linear(nn.Linear(d_model, d_model), GAIN_SMALL)

    def split_heads(self, x: torch.Tensor) -> torch.Tensor:
        # [*B, n, d] -> [*B, h, n, d_k]
        return x.unflatten(-1, (self.n_heads, self.d_k)).transpose(-2, -3)

    def forward(self, query_in: torch.Tensor, kv_in: torch.Tensor,
                logits_override: torch.Tensor | None = None):
        q = self.split_heads(self.q_proj(query_in))
        k = self.split_heads(self.k_proj(kv_in))
        v = self.split_heads(self.v_proj(kv_in))
        logits = q @ k.transpose(-1, -2) / math.sqrt(self.d_k)
        used = logits
        if logits_override is not None:
            if logits_override.shape != logits.shape:
                raise ValueError(f"logits_override has shape {tuple(logits_override.shape)}; expected the "
                                 f"logits' shape {tuple(logits.shape)} ([*B, heads, n, n])")
            used = logits_override
        if self.causal:
            n = used.shape[-1]
            mask = torch.ones(n, n, dtype=torch.bool, device=used.device).triu(1)
            used = used.masked_fill(mask, float("-inf"))
        out = torch.softmax(used, dim=-1) @ v  # [*B, h, n, d_k]
        out = out.transpose(-2, -3).flatten(-2)  # [*B, n, d]
        return self.out_proj(out), logits, q, k


def _mlp(d_model: int, d_ff: int) -> nn.Sequential:
    return nn.Sequential(_init_linear(nn.Linear(d_model, d_ff), GAIN_GELU), nn.GELU(),
                         _init_linear(nn.Linear(d_ff, d_model), GAIN_SMALL))


def _head(d_model: int, out_dim: int) -> nn.Sequential:
    return nn.Sequential(_init_linear(nn.Linear(d_model, d_model), GAIN_GELU), nn.GELU(),
                         nn.LayerNorm(d_model), _init_linear(nn.Linear(d_model, out_dim), GAIN_SMALL))


class EncoderBlock(nn.Module):
    """Post-LN: x = ln1(x + attn(x)); x = ln2(x + mlp(x)); attention unmasked."""

    def __init__(self, d_model: int, n_heads: int, d_ff: int) -> None:
        super().__init__()
        self.attn = Attention(d_model, n_heads, causal=False)
        self.ln1 = nn.LayerNorm(d_model)
        self.ln2 = nn.LayerNorm(d_model)
        self.mlp = _mlp(d_model, d_ff)

    def forward(self, x, logits_override=None):
        a, logits, q, k = self.attn(x, x, logits_override)
        x = self.ln1(x + a)
        return self.ln2(x + self.mlp(x)), logits, q, k


class DecoderBlock(nn.Module):
    """Causal self-attention over the action stream, then causal attention with the encoder
    output as queries and the decoder stream as keys/values (residual on the encoder output),
    then an MLP; post-LN throughout."""

    def __init__(self, d_model: int, n_heads: int, d_ff: int) -> None:
        super().__init__()
        self.self_attn = Attention(d_model, n_heads, causal=True)
        self.cross_attn = Attention(d_model, n_heads, causal=True)
        self.ln1 = nn.LayerNorm(d_model)
        self.ln2 = nn.LayerNorm(d_model)
        self.ln3 = nn.LayerNorm(d_model)
        self.mlp = _mlp(d_model, d_ff)

    def forward(self, x, rep):
        x = self.ln1(x + self.self_attn(x, x)[0])
        # Query position i is agent i's encoding; causality keeps it to decoder positions <= i,
        # which hold actions of agents < i (the stream is shifted right).
        x = self.ln2(rep + self.cross_attn(rep, x)[0])
        return self.ln3(x + self.mlp(x))


class ActionScale(nn.Module):
    """The Gaussian head's std, the same in every state: sigmoid(log_std) * 0.5 (so std < 0.5)."""

    def __init__(self, act_dim: int, std_init: float) -> None:
        super().__init__()
        self.log_std = nn.Parameter(torch.full((act_dim,), float(std_init)))

    @property
    def std(self) -> torch.Tensor:
        return torch.sigmoid(self.log_std) * 0.5

    def forward(self, loc: torch.Tensor) -> torch.Tensor:
        """The scale [*B, n, act_dim] of the means `loc`."""
        return self.std.expand_as(loc)


def _check(x: torch.Tensor, n_agents: int, dim: int, what: str) -> None:
    if x.dim() < 2 or x.shape[-2] != n_agents or x.shape[-1] != dim:
        raise ValueError(f"{what} must be [*B, n_agents={n_agents}, {dim}], got {tuple(x.shape)}")


class MATEncoder(nn.Module):
    """observations [*B, n, obs_dim] -> (encoding [*B, n, d_model], value [*B, n, 1]); `encode` also
    returns block 0's logits, q and k (attribution) and takes a replacement for those logits."""

    def __init__(self, obs_dim: int, n_agents: int, d_model: int, n_heads: int, n_blocks: int, d_ff: int, obs_norm: bool) -> None:
        super().__init__()
        self.obs_dim, self.n_agents, self.d_model = obs_dim, n_agents, d_model
        self.obs_norm = RunningNorm(obs_dim, active=obs_norm)  # inactive: kept (checkpoints' layout), not applied
        self.embed = nn.Sequential(nn.LayerNorm(obs_dim), _init_linear(nn.Linear(obs_dim, d_model), GAIN_GELU), nn.GELU())
        self.ln = nn.LayerNorm(d_model)
        self.blocks = nn.ModuleList(EncoderBlock(d_model, n_heads, d_ff) for _ in range(n_blocks))
        self.value_head = _head(d_model, 1)

    def attention_input(self, obs: torch.Tensor) -> torch.Tensor:
        """Input of block 0, [*B, n, d]: a per-agent function of that agent's raw obs."""
        _check(obs, self.n_agents, self.obs_dim, "obs")
        return self.ln(self.embed(self.obs_norm(obs)))

    def encode(self, obs: torch.Tensor, logits_override: torch.Tensor | None = None) -> MATEncoding:
        x = self.attention_input(obs)
        logits = q = k = None
        for b, block in enumerate(self.blocks):
            x, lg, qq, kk = block(x, logits_override if b == 0 else None)
            if b == 0:
                logits, q, k = lg, qq, kk
        return MATEncoding(rep=x, value=self.value_head(x), logits=logits, q=q, k=k)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        enc = self.encode(obs)
        return enc.rep, enc.value


class MATDecoder(nn.Module):
    """(encoding [*B, n, d_model], actions [*B, n, act_dim]) -> teacher-forced means [*B, n, act_dim]:
    one causal pass over the actions shifted right (a zero start token), so agent k's mean depends
    on the actions of agents < k only. `sample` rolls the actions out agent by agent."""

    def __init__(self, act_dim: int, n_agents: int, d_model: int, n_heads: int, n_blocks: int, d_ff: int) -> None:
        super().__init__()
        self.act_dim, self.n_agents, self.d_model = act_dim, n_agents, d_model
        self.embed = nn.Sequential(_init_linear(nn.Linear(act_dim, d_model), GAIN_GELU), nn.GELU())
        self.ln = nn.LayerNorm(d_model)
        self.blocks = nn.ModuleList(DecoderBlock(d_model, n_heads, d_ff) for _ in range(n_blocks))
        self.action_head = _head(d_model, act_dim)

    def forward(self, rep: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        _check(rep, self.n_agents, self.d_model, "rep")
        _check(actions, self.n_agents, self.act_dim, "actions")
        shifted = torch.cat([torch.zeros_like(actions[..., :1, :]), actions[..., :-1, :]], dim=-2)
        x = self.ln(self.embed(shifted))
        for block in self.blocks:
            x = block(x, rep)
        return self.action_head(x)

    def autoregress(self, rep: torch.Tensor, pick) -> torch.Tensor:
        """Actions [*B, n, act_dim], agent k's `pick(mean_k)` fed to agents > k."""
        # n decoder passes; positions > k hold zeros but the causal masks keep them out of position k.
        n = self.n_agents
        chosen: list[torch.Tensor] = []
        pad = torch.zeros(*rep.shape[:-2], 1, self.act_dim, dtype=rep.dtype, device=rep.device)
        for k in range(n):
            actions = torch.cat(chosen + [pad] * (n - k), dim=-2)
            mean_k = self(rep, actions)[..., k, :]
            chosen.append(pick(mean_k).unsqueeze(-2))
        return torch.cat(chosen, dim=-2)

    def sample(self, rep: torch.Tensor, std: torch.Tensor, deterministic: bool = False):
        """(action [*B, n, act_dim], log_prob [*B, n]): autoregressive, each agent's action drawn from
        N(mean, std) (deterministic: the mean) before the next agent's mean is computed."""
        means: list[torch.Tensor] = []

        def pick(mean_k):
            means.append(mean_k)
            return mean_k if deterministic else mean_k + std * torch.randn_like(mean_k)

        action = self.autoregress(rep, pick)
        mean = torch.stack(means, dim=-2)
        return action, Independent(Normal(mean, std.expand_as(mean)), 1).log_prob(action)


# The weights' names in checkpoints (eama-checkpoint-v1): flat, as this model was first written.
# state_dict() writes them and load_state_dict() reads them (and the module paths), so checkpoints
# and every digest of one (eama.studies.policies.weights_digest) stay as they were. Module path -> stored.
STORED_NAMES = (("action_scale.log_std", "log_std"), ("encoder.obs_norm.", "obs_norm."), ("encoder.embed.", "obs_embed."),
                ("encoder.ln.", "enc_ln."), ("encoder.blocks.", "enc_blocks."), ("encoder.value_head.", "value_head."),
                ("decoder.embed.", "act_embed."), ("decoder.ln.", "dec_ln."), ("decoder.blocks.", "dec_blocks."),
                ("decoder.action_head.", "action_head."))


def _renamed(name: str, pairs) -> str:
    for old, new in pairs:
        if name == old or (old.endswith(".") and name.startswith(old)):
            return new + name[len(old):]
    return name


def stored_name(path: str) -> str:
    """A module path's name in checkpoints ("encoder.blocks.0.attn.q_proj.weight" -> "enc_blocks.0....")."""
    return _renamed(path, STORED_NAMES)


def _to_stored(module, state_dict, prefix, local_metadata) -> None:
    keys = [k for k in state_dict if k.startswith(prefix)]
    for k in keys:  # re-inserted in order: this module's entries are the last ones written
        state_dict[prefix + stored_name(k[len(prefix):])] = state_dict.pop(k)


def _from_stored(module, state_dict, prefix, *args) -> None:
    back = [(new, old) for old, new in STORED_NAMES]  # module paths pass unchanged
    for k in [k for k in state_dict if k.startswith(prefix)]:
        state_dict[prefix + _renamed(k[len(prefix):], back)] = state_dict.pop(k)


@register_model("mat", options=MatOptions)
class MultiAgentTransformer(nn.Module):
    """MAT policy + per-agent value: `action_scale`, `encoder`, `decoder` (in this order: the
    parameters' order, which optimiser states in checkpoints follow).

    Args:
        obs_dim, act_dim: per-agent observation / action sizes.
        n_agents: number of agents in the team (>= 1). Inputs must have this many agents.
        d_model: hidden size (the paper: 64). n_heads: attention heads (paper: 1).
        n_blocks: blocks in the encoder and in the decoder (paper: 1).
        d_ff: MLP hidden size; None: d_model (the reference MAT uses a 1x-wide MLP).
        obs_norm: standardise observations before the encoder (False: raw, as the public MAT).
    Option defaults come from `MatOptions`.
        std_init: initial value of the raw `log_std` parameter; the std is
            sigmoid(log_std) * 0.5, so 1.0 gives std ~0.366 (the reference's init) and std < 0.5 always.

    With n_blocks > 1, `logits`, `q`, `k` and `logits_override` refer to encoder block 0
    only (the block whose inputs are the per-agent embeddings of the raw observations);
    later blocks compute their own attention unchanged.
    The action mean is the raw Gaussian-head output (no squashing); the env clips to [-1, 1].
    `state_dict()` names the weights as checkpoints do (STORED_NAMES).
    """

    def __init__(self, obs_dim: int, act_dim: int, n_agents: int, d_model: int = _D.d_model, n_heads: int = _D.n_heads,
                 n_blocks: int = _D.n_blocks, d_ff: int | None = None, std_init: float = _D.std_init,
                 obs_norm: bool = _D.obs_norm) -> None:
        super().__init__()
        for name, v in (("obs_dim", obs_dim), ("act_dim", act_dim), ("n_agents", n_agents),
                        ("d_model", d_model), ("n_heads", n_heads), ("n_blocks", n_blocks)):
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive int, got {v!r}")
        d_ff = d_model if d_ff is None else d_ff
        self.obs_dim, self.act_dim, self.n_agents = obs_dim, act_dim, n_agents
        self.d_model, self.n_heads, self.n_blocks, self.d_ff = d_model, n_heads, n_blocks, d_ff
        self.d_k = d_model // n_heads
        self.action_scale = ActionScale(act_dim, std_init)  # no random draw: the initialisation stays the same
        self.encoder = MATEncoder(obs_dim, n_agents, d_model, n_heads, n_blocks, d_ff, bool(obs_norm))
        self.decoder = MATDecoder(act_dim, n_agents, d_model, n_heads, n_blocks, d_ff)
        self.register_state_dict_post_hook(_to_stored)
        self.register_load_state_dict_pre_hook(_from_stored)

    # -- helpers -------------------------------------------------------------------------
    def model_kwargs(self) -> dict[str, Any]:
        """Constructor kwargs (the checkpoint's `model_kwargs`). std_init is irrelevant once
        log_std is loaded from a state dict."""
        return dict(obs_dim=self.obs_dim, act_dim=self.act_dim, n_agents=self.n_agents, d_model=self.d_model,
                    n_heads=self.n_heads, n_blocks=self.n_blocks, d_ff=self.d_ff, obs_norm=self.obs_norm.active)

    @property
    def obs_norm(self) -> RunningNorm:
        return self.encoder.obs_norm

    @property
    def log_std(self) -> nn.Parameter:
        return self.action_scale.log_std

    @property
    def std(self) -> torch.Tensor:
        return self.action_scale.std

    def tensordict_modules(self, team: str):
        """(actor, critic): the encoder and decoder as TensorDictModules (eama.models.mat_modules)."""
        from eama.models.mat_modules import mat_actor_critic

        return mat_actor_critic(self, team)

    # -- encoder / decoder ---------------------------------------------------------------
    def attention_input(self, obs: torch.Tensor) -> torch.Tensor:
        """Input of encoder block 0, [*B, n, d]: a per-agent function of that agent's raw obs."""
        return self.encoder.attention_input(obs)

    def encode(self, obs: torch.Tensor, logits_override: torch.Tensor | None = None) -> MATEncoding:
        return self.encoder.encode(obs, logits_override)

    # -- policy API ----------------------------------------------------------------------
    def act(self, obs: torch.Tensor, deterministic: bool = False):
        """Autoregressive rollout: (action [*B,n,act], log_prob [*B,n], value [*B,n,1])."""
        enc = self.encode(obs)
        action, log_prob = self.decoder.sample(enc.rep, self.std, deterministic)
        return action, log_prob, enc.value

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """Per-agent value [*B, n, 1] from the encoder alone (no decoding)."""
        return self.encode(obs).value

    def dist(self, obs: torch.Tensor, actions: torch.Tensor):
        """(Independent(Normal(mean, std), 1) with batch shape [*B, n], value [*B, n, 1]) from ONE
        teacher-forced decoder pass over the given actions."""
        enc = self.encode(obs)
        mean = self.decoder(enc.rep, actions)
        return Independent(Normal(mean, self.action_scale(mean)), 1), enc.value

    def deterministic_actions(self, obs: torch.Tensor, logits_override: torch.Tensor | None = None) -> torch.Tensor:
        """Autoregressive mean actions with the means fed forward; differentiable end to end
        (w.r.t. obs and logits_override)."""
        return self.decoder.autoregress(self.encode(obs, logits_override).rep, lambda m: m)
