"""MLP team policy: the paper's baseline (Sections 5.2-5.3).

One actor MLP and one critic MLP whose parameters are shared by every agent of a team
(agents are rows of the same batch). Gaussian actions with a state-independent std.
The critic is local (each agent's own observation) by default; `centralised_critic=True`
feeds it the whole team's observations plus a one-hot agent index. `shared_trunk=True` is the
authors' public network instead (rl_games `separate: False`): one MLP trunk, a linear action
head and a linear value head on top of it.

The public methods mirror `MultiAgentTransformer` (`obs_norm`, `act`, `dist`, `value`) so the
TorchRL wrappers in `eama.models.policy` treat both architectures alike.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import torch
from torch import nn
from torch.distributions import Independent, Normal

from eama.models.normalization import RunningNorm
from eama.models.registry import register_model

ACTIVATIONS = {"elu": nn.ELU, "tanh": nn.Tanh, "relu": nn.ReLU, "gelu": nn.GELU}


@dataclass
class MlpOptions:
    """Options of arch "mlp" (teams.<team>.mlp.*); these defaults are the only ones (profile=authors
    overrides hidden, shared_trunk, std_init and obs_clip: conf/profile/authors.yaml)."""

    hidden: List[int] = field(default_factory=lambda: [128, 128])  # hidden widths of actor and critic (74k parameters in 3a2b)
    centralised_critic: bool = False  # true: the critic sees all teammates' observations
    std_init: float = 0.5  # initial action std (state-independent)
    activation: str = "elu"  # elu | tanh | relu | gelu
    shared_trunk: bool = False  # true: actor and critic heads on one trunk (the authors' network)
    obs_clip: Optional[float] = None  # clamp standardised observations to +-obs_clip (rl_games': 5, profile=authors); null: no clamp

    def validate(self, prefix: str) -> list[str]:
        errs = []
        if not self.hidden or min(self.hidden) < 1:
            errs.append(f"{prefix}.hidden must be a non-empty list of widths >= 1, got {self.hidden}")
        if self.activation not in ACTIVATIONS:
            errs.append(f"{prefix}.activation={self.activation!r} unknown; expected one of {sorted(ACTIVATIONS)}")
        if not self.std_init > 0:
            errs.append(f"{prefix}.std_init must be > 0, got {self.std_init}")
        if self.shared_trunk and self.centralised_critic:
            errs.append(f"{prefix}: shared_trunk and centralised_critic exclude each other")
        if self.obs_clip is not None and not (math.isfinite(self.obs_clip) and self.obs_clip > 0):
            errs.append(f"{prefix}.obs_clip must be a number > 0 or null (no clamp), got {self.obs_clip}")
        return errs


_D = MlpOptions()


def _layers(in_dim: int, hidden: Sequence[int], activation: str) -> list[nn.Module]:
    layers: list[nn.Module] = []
    dim = in_dim
    for h in hidden:
        lin = nn.Linear(dim, h)
        nn.init.orthogonal_(lin.weight, math.sqrt(2))
        nn.init.zeros_(lin.bias)
        layers += [lin, ACTIVATIONS[activation]()]
        dim = h
    return layers


def _head(in_dim: int, out_dim: int, out_gain: float) -> nn.Linear:
    head = nn.Linear(in_dim, out_dim)
    # Small policy-head gain keeps initial means near 0 (actions centred in [-1, 1]).
    nn.init.orthogonal_(head.weight, out_gain)
    nn.init.zeros_(head.bias)
    return head


def _mlp(in_dim: int, hidden: Sequence[int], out_dim: int, activation: str, out_gain: float) -> nn.Sequential:
    return nn.Sequential(*_layers(in_dim, hidden, activation), _head(hidden[-1] if hidden else in_dim, out_dim, out_gain))


@register_model("mlp", options=MlpOptions)
class MLPTeamPolicy(nn.Module):
    """Per-agent actor and critic, parameters shared within the team.

    Args:
        obs_dim, act_dim, n_agents: from the env's specs.
        hidden: hidden widths of both MLPs.
        centralised_critic: critic sees all teammates' observations (+ agent one-hot).
        std_init: initial action std (state-independent, learned as log-std).
        activation: one of elu/tanh/relu/gelu.
        shared_trunk: actor and critic share the hidden layers (linear heads on one trunk).
        obs_clip: the observation normaliser's clamp (None: none).
    Option defaults come from `MlpOptions`.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        n_agents: int,
        hidden: Sequence[int] = tuple(_D.hidden),
        centralised_critic: bool = _D.centralised_critic,
        std_init: float = _D.std_init,
        activation: str = _D.activation,
        shared_trunk: bool = _D.shared_trunk,
        obs_clip: float | None = _D.obs_clip,
    ) -> None:
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"MLPTeamPolicy: unknown activation {activation!r}; expected one of {sorted(ACTIVATIONS)}")
        if std_init <= 0:
            raise ValueError(f"MLPTeamPolicy: std_init must be > 0, got {std_init}")
        self.obs_dim, self.act_dim, self.n_agents = int(obs_dim), int(act_dim), int(n_agents)
        self.centralised_critic = bool(centralised_critic)
        self.shared_trunk = bool(shared_trunk)
        if self.shared_trunk and self.centralised_critic:
            raise ValueError("MLPTeamPolicy: shared_trunk and centralised_critic exclude each other "
                             "(the critic would need another input than the actor)")
        hidden = [int(h) for h in hidden]
        self.obs_norm = RunningNorm(self.obs_dim, clip=obs_clip)
        if self.shared_trunk:
            self.trunk = nn.Sequential(*_layers(self.obs_dim, hidden, activation))
            self.actor = _head(hidden[-1], self.act_dim, out_gain=0.01)
            self.critic = _head(hidden[-1], 1, out_gain=1.0)
        else:
            self.trunk = nn.Identity()
            self.actor = _mlp(self.obs_dim, hidden, self.act_dim, activation, out_gain=0.01)
            critic_in = self.obs_dim * self.n_agents + self.n_agents if self.centralised_critic else self.obs_dim
            self.critic = _mlp(critic_in, hidden, 1, activation, out_gain=1.0)
        self.log_std = nn.Parameter(torch.full((self.act_dim,), math.log(std_init)))

    def _check(self, obs: torch.Tensor) -> None:
        if obs.shape[-2:] != (self.n_agents, self.obs_dim):
            raise ValueError(
                f"MLPTeamPolicy expects observations [..., {self.n_agents}, {self.obs_dim}], got {tuple(obs.shape)}"
            )

    def _critic_input(self, x: torch.Tensor) -> torch.Tensor:
        if not self.centralised_critic:
            return x
        team = x.flatten(-2).unsqueeze(-2).expand(*x.shape[:-1], self.n_agents * self.obs_dim)
        eye = torch.eye(self.n_agents, dtype=x.dtype, device=x.device).expand(*x.shape[:-1], self.n_agents)
        return torch.cat([team, eye], -1)

    def _heads(self, obs: torch.Tensor):
        self._check(obs)
        x = self.trunk(self.obs_norm(obs))
        mean = self.actor(x)
        value = self.critic(self._critic_input(x))
        std = self.log_std.exp().expand_as(mean)
        return mean, std, value

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """Per-agent value [*B, n, 1] (in the critic's normalised units)."""
        self._check(obs)
        return self.critic(self._critic_input(self.trunk(self.obs_norm(obs))))

    def dist(self, obs: torch.Tensor, actions: torch.Tensor | None = None):
        """(Independent(Normal) with batch [*B, n], value [*B, n, 1]); `actions` unused (no autoregression)."""
        mean, std, value = self._heads(obs)
        return Independent(Normal(mean, std), 1), value

    def act(self, obs: torch.Tensor, deterministic: bool = False):
        """(action [*B, n, act], log_prob [*B, n], value [*B, n, 1])."""
        d, value = self.dist(obs)
        action = d.mean if deterministic else d.sample()
        return action, d.log_prob(action), value
