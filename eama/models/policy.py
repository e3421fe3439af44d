"""A team model's TorchRL modules: an actor with `get_dist` and a critic (`team_modules`).

A model that builds its own (`tensordict_modules(team)`: MAT's encoder and decoder,
eama.models.mat_modules) gets those; any other is wrapped here. The wrappers hold ONE nn.Module
(the team model) that keeps the team-model contract written in eama/models/registry.py:
obs_norm, act(obs, deterministic), dist(obs, actions), value(obs).

- `TeamActor.forward` (rollout) samples actions (autoregressively for MAT) and writes
  (team,"action"), (team,"action_log_prob"), (team,"state_value").
- `TeamActor.get_dist(td)` is what ClipPPOLoss calls at loss time: ONE teacher-forced pass on the
  stored actions (TorchRL's PPOLoss accepts any actor with `get_dist`, see torchrl-mat-notes.md).
- `TeamCritic` writes (team,"state_value") from the same model (MAT's value head sits on the
  encoder, so actor and critic share parameters; ClipPPOLoss deduplicates them).

Values are in the critic's *normalised* units; `eama.algo.ppo` de-normalises for GAE.
"""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, TensorDictModuleBase, interaction_type
from torch import nn

SHARED_VALUE = "_value_from_dist"  # one-shot hand-over from get_dist to the critic in the loss
_DETERMINISTIC = {InteractionType.DETERMINISTIC, InteractionType.MODE, InteractionType.MEAN, InteractionType.MEDIAN}


def model_value(model: nn.Module, obs: torch.Tensor) -> torch.Tensor:
    """Per-agent value [*B, n, 1] without sampling (MLP: critic only; MAT: encoder only)."""
    return model.value(obs)


def team_modules(model: nn.Module, team: str):
    """(actor, critic) of `team`: the model's own `tensordict_modules(team)`, else TeamActor and TeamCritic."""
    own = getattr(model, "tensordict_modules", None)
    return own(team) if own is not None else (TeamActor(model, team), TeamCritic(model, team))


class TeamActor(TensorDictModuleBase):
    """Rollout actor for one team; deterministic (means) under set_exploration_type(DETERMINISTIC)."""

    def __init__(self, model: nn.Module, team: str) -> None:
        super().__init__()
        self.model = model
        self.team = team
        self.obs_key = (team, "observation")
        self.action_key = (team, "action")
        self.log_prob_key = (team, "action_log_prob")
        self.value_key = (team, "state_value")
        self.in_keys = [self.obs_key]
        self.out_keys = [self.action_key, self.log_prob_key, self.value_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs = tensordict.get(self.obs_key)
        deterministic = interaction_type() in _DETERMINISTIC
        action, log_prob, value = self.model.act(obs, deterministic=deterministic)
        tensordict.set(self.action_key, action)
        tensordict.set(self.log_prob_key, log_prob)
        tensordict.set(self.value_key, value)
        return tensordict

    def get_dist(self, tensordict: TensorDictBase):
        """Distribution of the stored actions, one teacher-forced pass (batch [*B, n]).

        The value computed in the same pass is left in `tensordict` under (team, SHARED_VALUE):
        ClipPPOLoss hands the same tensordict to the critic next, which then skips a second
        encoder pass (MAT's value head sits on the encoder).
        """
        dist, value = self.model.dist(tensordict.get(self.obs_key), tensordict.get(self.action_key))
        tensordict.set((self.team, SHARED_VALUE), value)
        return dist


class TeamCritic(TensorDictModuleBase):
    """Writes (team,"state_value") [*B, n, 1] from the team model."""

    def __init__(self, model: nn.Module, team: str) -> None:
        super().__init__()
        self.model = model
        self.team = team
        self.obs_key = (team, "observation")
        self.value_key = (team, "state_value")
        self.in_keys = [self.obs_key]
        self.out_keys = [self.value_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        value = tensordict.pop((self.team, SHARED_VALUE), None)  # from get_dist on this same batch
        if value is None:
            value = model_value(self.model, tensordict.get(self.obs_key))
        tensordict.set(self.value_key, value)
        return tensordict
