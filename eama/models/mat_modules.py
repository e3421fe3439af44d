"""MAT's encoder and decoder as TensorDictModules, composed into a team's actor and critic.

Keys, all under the team (e.g. ("ants", "encoding")):

    encoder  (observation)           -> (encoding, state_value)     MATEncoder
    sampler  (encoding)              -> (action, action_log_prob)   MATDecoder.sample, agent by agent
    decoder  (encoding, action)      -> (loc)                       MATDecoder, teacher-forced
    scale    (loc)                   -> (scale)                     ActionScale

- The actor (rollout) is TensorDictSequential(encoder, sampler); it returns action, action_log_prob
  and state_value (the encoding stays out of the collected batch). Deterministic (the means) under
  set_exploration_type(DETERMINISTIC).
- `actor.get_dist(td)` is what ClipPPOLoss calls: a ProbabilisticTensorDictSequential of the encoder,
  the teacher-forced decoder and the scale, one pass over the stored actions. Its encoder writes the
  value under (team, SHARED_VALUE), not state_value (the loss still needs the stored one to clip the
  value loss), and the critic, which ClipPPOLoss runs next on the same tensordict, takes it from there
  instead of a second encoder pass.
- The critic writes (team, "state_value") from the encoder.
"""
from __future__ import annotations

from tensordict import TensorDictBase
from tensordict.nn import (
    ProbabilisticTensorDictModule,
    ProbabilisticTensorDictSequential,
    TensorDictModule,
    TensorDictModuleBase,
    TensorDictSequential,
    interaction_type,
)
from torch import nn
from torch.distributions import Independent, Normal

from eama.models.policy import _DETERMINISTIC, SHARED_VALUE


def independent_normal(loc, scale) -> Independent:
    """The policy's distribution: independent Gaussian action dims, batch shape [*B, n]."""
    return Independent(Normal(loc, scale), 1)


class MATSampler(nn.Module):
    """encoding -> (action, log_prob): the decoder's autoregressive rollout (the means when the
    interaction type is deterministic)."""

    def __init__(self, decoder: nn.Module, scale: nn.Module) -> None:
        super().__init__()
        self.decoder, self.scale = decoder, scale

    def forward(self, rep):
        return self.decoder.sample(rep, self.scale.std, deterministic=interaction_type() in _DETERMINISTIC)


class MATActor(TensorDictSequential):
    """The rollout (encoder, sampler) with the loss's `get_dist` (encoder, decoder, scale)."""

    def __init__(self, encoder: TensorDictModule, sampler: TensorDictModule, dist: ProbabilisticTensorDictSequential,
                 selected_out_keys: list) -> None:
        super().__init__(encoder, sampler, selected_out_keys=selected_out_keys)
        self.dist = dist

    def get_dist(self, tensordict: TensorDictBase):
        return self.dist.get_dist(tensordict)


class MATCritic(TensorDictModuleBase):
    """(team, "state_value") from the encoder, or the value get_dist just left in the same tensordict."""

    def __init__(self, encoder: TensorDictModule, team: str) -> None:
        super().__init__()
        self.encoder = encoder
        self.shared_key, self.value_key = (team, SHARED_VALUE), (team, "state_value")
        self.in_keys, self.out_keys = list(encoder.in_keys), [self.value_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        value = tensordict.pop(self.shared_key, None)  # from get_dist on this same batch
        if value is None:
            return self.encoder(tensordict)
        tensordict.set(self.value_key, value)
        return tensordict


def mat_actor_critic(model: nn.Module, team: str) -> tuple[MATActor, MATCritic]:
    """The actor and critic of `team` over one MultiAgentTransformer (they share its parameters)."""
    obs, enc, value = (team, "observation"), (team, "encoding"), (team, "state_value")
    action, log_prob, loc, scale = (team, "action"), (team, "action_log_prob"), (team, "loc"), (team, "scale")
    encoder = TensorDictModule(model.encoder, in_keys=[obs], out_keys=[enc, value])
    sampler = TensorDictModule(MATSampler(model.decoder, model.action_scale), in_keys=[enc], out_keys=[action, log_prob])
    dist = ProbabilisticTensorDictSequential(
        TensorDictModule(model.encoder, in_keys=[obs], out_keys=[enc, (team, SHARED_VALUE)]),
        TensorDictModule(model.decoder, in_keys=[enc, action], out_keys=[loc]),
        TensorDictModule(model.action_scale, in_keys=[loc], out_keys=[scale]),
        ProbabilisticTensorDictModule(in_keys={"loc": loc, "scale": scale}, out_keys=[action],
                                      distribution_class=independent_normal),
    )
    actor = MATActor(encoder, sampler, dist, selected_out_keys=[action, log_prob, value])
    return actor, MATCritic(encoder, team)


__all__ = ["MATActor", "MATCritic", "MATSampler", "independent_normal", "mat_actor_critic"]
