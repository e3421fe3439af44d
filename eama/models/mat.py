"""Multi-Agent Transformer (MAT) for continuous actions.

Encoder: per-agent observation embedding, post-LN block(s) with UNMASKED self-attention over
agents, a value head per agent. Decoder: embedded (shifted) joint actions, causal
self-attention, a causal attention whose queries are the encoder output and whose keys/values
are the decoder stream, an MLP, and a Gaussian head with a state-independent std.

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
    """Options of arch "mat" (teams.<team>.mat.*); these defaults are the only ones (docs/training.md)."""

    d_model: int = 64  # embedding width (paper: 64)
    n_heads: int = 1  # attention heads (paper: 1)
    n_blocks: int = 1  # encoder and decoder blocks (paper: 1)
    d_ff: int = 64  # feed-forward width: d_model, as the reference MAT (1x-wide MLP); 4x cheaper than 256
    std_init: float = 1.0  # initial raw log-std (std = sigmoid(log_std) * 0.5, about 0.37)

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


@register_model("mat", options=MatOptions)
class MultiAgentTransformer(nn.Module):
    """MAT policy + per-agent value.

    Args:
        obs_dim, act_dim: per-agent observation / action sizes.
        n_agents: number of agents in the team (>= 1). Inputs must have this many agents.
        d_model: hidden size (the paper: 64). n_heads: attention heads (paper: 1).
        n_blocks: blocks in the encoder and in the decoder (paper: 1).
        d_ff: MLP hidden size; None: d_model (the reference MAT uses a 1x-wide MLP).
    Option defaults come from `MatOptions`.
        std_init: initial value of the raw `log_std` parameter; the std is
            sigmoid(log_std) * 0.5, so 1.0 gives std ~0.366 (the reference's init) and std < 0.5 always.

    With n_blocks > 1, `logits`, `q`, `k` and `logits_override` refer to encoder block 0
    only (the block whose inputs are the per-agent embeddings of the raw observations);
    later blocks compute their own attention unchanged.
    The action mean is the raw Gaussian-head output (no squashing); the env clips to [-1, 1].
    """

    def __init__(self, obs_dim: int, act_dim: int, n_agents: int, d_model: int = _D.d_model, n_heads: int = _D.n_heads,
                 n_blocks: int = _D.n_blocks, d_ff: int | None = None, std_init: float = _D.std_init) -> None:
        super().__init__()
        for name, v in (("obs_dim", obs_dim), ("act_dim", act_dim), ("n_agents", n_agents),
                        ("d_model", d_model), ("n_heads", n_heads), ("n_blocks", n_blocks)):
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive int, got {v!r}")
        d_ff = d_model if d_ff is None else d_ff
        self.obs_dim, self.act_dim, self.n_agents = obs_dim, act_dim, n_agents
        self.d_model, self.n_heads, self.n_blocks, self.d_ff = d_model, n_heads, n_blocks, d_ff
        self.d_k = d_model // n_heads

        self.obs_norm = RunningNorm(obs_dim)
        self.obs_embed = nn.Sequential(nn.LayerNorm(obs_dim), _init_linear(nn.Linear(obs_dim, d_model), GAIN_GELU),
                                       nn.GELU())
        self.enc_ln = nn.LayerNorm(d_model)
        self.enc_blocks = nn.ModuleList(EncoderBlock(d_model, n_heads, d_ff) for _ in range(n_blocks))
        self.value_head = _head(d_model, 1)

        self.act_embed = nn.Sequential(_init_linear(nn.Linear(act_dim, d_model), GAIN_GELU), nn.GELU())
        self.dec_ln = nn.LayerNorm(d_model)
        self.dec_blocks = nn.ModuleList(DecoderBlock(d_model, n_heads, d_ff) for _ in range(n_blocks))
        self.action_head = _head(d_model, act_dim)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(std_init)))

    # -- helpers -------------------------------------------------------------------------
    def model_kwargs(self) -> dict[str, Any]:
        """Constructor kwargs (the checkpoint's `model_kwargs`). std_init is irrelevant once
        log_std is loaded from a state dict."""
        return dict(obs_dim=self.obs_dim, act_dim=self.act_dim, n_agents=self.n_agents, d_model=self.d_model,
                    n_heads=self.n_heads, n_blocks=self.n_blocks, d_ff=self.d_ff)

    def _check(self, x: torch.Tensor, dim: int, what: str) -> None:
        if x.dim() < 2 or x.shape[-2] != self.n_agents or x.shape[-1] != dim:
            raise ValueError(f"{what} must be [*B, n_agents={self.n_agents}, {dim}], got {tuple(x.shape)}")

    @property
    def std(self) -> torch.Tensor:
        return torch.sigmoid(self.log_std) * 0.5

    def attention_input(self, obs: torch.Tensor) -> torch.Tensor:
        """Input of encoder block 0, [*B, n, d]: a per-agent function of that agent's raw obs."""
        self._check(obs, self.obs_dim, "obs")
        return self.enc_ln(self.obs_embed(self.obs_norm(obs)))

    # -- encoder / decoder ---------------------------------------------------------------
    def encode(self, obs: torch.Tensor, logits_override: torch.Tensor | None = None) -> MATEncoding:
        x = self.attention_input(obs)
        logits = q = k = None
        for b, block in enumerate(self.enc_blocks):
            x, lg, qq, kk = block(x, logits_override if b == 0 else None)
            if b == 0:
                logits, q, k = lg, qq, kk
        return MATEncoding(rep=x, value=self.value_head(x), logits=logits, q=q, k=k)

    def decode(self, rep: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Teacher-forced means [*B, n, act_dim]: one causal pass over actions shifted right
        (a zero start token), so agent k's mean depends on actions of agents < k only."""
        self._check(rep, self.d_model, "rep")
        self._check(actions, self.act_dim, "actions")
        shifted = torch.cat([torch.zeros_like(actions[..., :1, :]), actions[..., :-1, :]], dim=-2)
        x = self.dec_ln(self.act_embed(shifted))
        for block in self.dec_blocks:
            x = block(x, rep)
        return self.action_head(x)

    def _autoregress(self, rep: torch.Tensor, pick) -> torch.Tensor:
        # n decoder passes; positions > k hold zeros but the causal masks keep them out of position k.
        n = self.n_agents
        chosen: list[torch.Tensor] = []
        pad = torch.zeros(*rep.shape[:-2], 1, self.act_dim, dtype=rep.dtype, device=rep.device)
        for k in range(n):
            actions = torch.cat(chosen + [pad] * (n - k), dim=-2)
            mean_k = self.decode(rep, actions)[..., k, :]
            chosen.append(pick(mean_k).unsqueeze(-2))
        return torch.cat(chosen, dim=-2)

    # -- policy API ----------------------------------------------------------------------
    def act(self, obs: torch.Tensor, deterministic: bool = False):
        """Autoregressive rollout: (action [*B,n,act], log_prob [*B,n], value [*B,n,1])."""
        enc = self.encode(obs)
        std = self.std
        means: list[torch.Tensor] = []

        def pick(mean_k):
            means.append(mean_k)
            return mean_k if deterministic else mean_k + std * torch.randn_like(mean_k)

        action = self._autoregress(enc.rep, pick)
        mean = torch.stack(means, dim=-2)
        log_prob = Independent(Normal(mean, std.expand_as(mean)), 1).log_prob(action)
        return action, log_prob, enc.value

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """Per-agent value [*B, n, 1] from the encoder alone (no decoding)."""
        return self.encode(obs).value

    def dist(self, obs: torch.Tensor, actions: torch.Tensor):
        """(Independent(Normal(mean, std), 1) with batch shape [*B, n], value [*B, n, 1]) from ONE
        teacher-forced decoder pass over the given actions."""
        enc = self.encode(obs)
        mean = self.decode(enc.rep, actions)
        return Independent(Normal(mean, self.std.expand_as(mean)), 1), enc.value

    def deterministic_actions(self, obs: torch.Tensor, logits_override: torch.Tensor | None = None) -> torch.Tensor:
        """Autoregressive mean actions with the means fed forward; differentiable end to end
        (w.r.t. obs and logits_override)."""
        return self._autoregress(self.encode(obs, logits_override).rep, lambda m: m)
