"""The toy team model of the registry and plugin tests: the smallest feed-forward model keeping
the contract of eama/models/registry.py (a plugin module in tests/test_plugins.py registers it
from here, so the one toy serves both)."""
import dataclasses
import math

import torch
from torch import nn
from torch.distributions import Independent, Normal

from eama.models.normalization import RunningNorm


@dataclasses.dataclass
class ToyOptions:
    hidden: int = 8
    std_init: float = 0.5


class ToyModel(nn.Module):
    """The smallest feed-forward team model keeping the contract of eama/models/registry.py."""

    def __init__(self, obs_dim, act_dim, n_agents, hidden=ToyOptions.hidden, std_init=ToyOptions.std_init):
        super().__init__()
        self.obs_norm = RunningNorm(obs_dim)
        self.trunk = nn.Sequential(nn.Linear(obs_dim, hidden), nn.Tanh())
        self.mu, self.v = nn.Linear(hidden, act_dim), nn.Linear(hidden, 1)
        self.log_std = nn.Parameter(torch.full((act_dim,), math.log(std_init)))

    def value(self, obs):
        return self.v(self.trunk(self.obs_norm(obs)))

    def dist(self, obs, actions=None):
        h = self.trunk(self.obs_norm(obs))
        mean = self.mu(h)
        return Independent(Normal(mean, self.log_std.exp().expand_as(mean)), 1), self.v(h)

    def act(self, obs, deterministic=False):
        d, v = self.dist(obs)
        a = d.mean if deterministic else d.sample()
        return a, d.log_prob(a), v
