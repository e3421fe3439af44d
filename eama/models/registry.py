"""The model registry: every team architecture by name, with its options dataclass.

    @register_model("mlp", options=MlpOptions)
    class MLPTeamPolicy(nn.Module): ...

A module in eama/models/ registers its class when imported; `registered_models()`, `get_model()`
and `model_spec()` import every module of the package first, so a new file there is picked up
with no other edit. eama.schema.config gives each team one options block per registered arch
(teams.<team>.<arch>.<option>, defaults from the options dataclass), the Hydra tree gets the same
blocks (eama.schema.config.hydra_model_defaults), and the model tests are parametrised over the registry.

The team-model contract (what eama.models.policy, eama.algo.ppo, eama.training.experiment, eama.evaluate,
eama.crossplay and eama.storage.checkpoint call; tests/test_policy.py checks it for every registered arch):

- ``cls(obs_dim, act_dim, n_agents, **options)``: ``options`` are the fields of the options
  dataclass; a keyword default of the constructor, if it has one, equals that field's default.
  ``cls(**model_kwargs)`` rebuilds the model from a checkpoint's ``model_kwargs`` (the three
  dims plus the options), so every constructor argument must be a plain value (JSON-like).
- ``obs_norm``: an ``eama.models.normalization.RunningNorm(obs_dim)`` inside the model, applied to the raw
  observations unless built inactive (a MAT with ``obs_norm=False``); the learner calls ``obs_norm.update(obs)``
  on collected data.
- ``act(obs, deterministic=False) -> (action [*B, n, act_dim], log_prob [*B, n], value [*B, n, 1])``
  for observations ``[*B, n, obs_dim]``; ``deterministic=True`` returns the means.
- ``dist(obs, actions) -> (distribution with batch shape [*B, n] and event [act_dim], value [*B, n, 1])``:
  the distribution PPO's loss evaluates the stored ``actions`` under (an autoregressive model
  conditions on them teacher-forced; a feed-forward one may ignore them).
- ``value(obs) -> [*B, n, 1]``: the value alone, in the critic's normalised units.
- Recurrent state: not supported in this version (the collector and PPO carry no hidden state);
  ``register_model(..., recurrent=True)`` is refused.
- Optional ``tensordict_modules(team) -> (actor, critic)``: the model's own TorchRL modules (MAT's
  encoder and decoder as TensorDictModules, eama.models.mat_modules): the actor writes (team,
  "action" | "action_log_prob" | "state_value") from (team, "observation") and has ``get_dist(td)``
  (the distribution of the stored actions, as ``dist``); the critic writes (team, "state_value").
  Without it, eama.models.policy wraps ``act``, ``dist`` and ``value`` (TeamActor, TeamCritic).
- Optional extras used only by the attribution pipeline (arch "mat"): ``encode``,
  ``deterministic_actions(obs, logits_override)``, ``model_kwargs()``.

Options dataclasses may define ``validate(prefix) -> list[str]`` (one message per problem, each
starting with ``prefix``, e.g. "teams.ants.mlp"); eama.schema.config.Config.validate collects them.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from torch import nn

from eama.utils.registry import Registry


class UnknownModelError(ValueError):
    """An arch name that no model registered."""


@dataclass(frozen=True)
class ModelSpec:
    name: str
    cls: type[nn.Module]
    options: type  # a dataclass: the model's options, with their defaults

    def default_options(self) -> Any:
        return self.options()


MODELS = Registry("arch", __name__.rpartition(".")[0], Path(__file__).parent, UnknownModelError)


def register_model(name: str, options: type, cls: type[nn.Module] | None = None,
                   recurrent: bool = False) -> Callable | type:
    """Register `cls` as arch `name` with its options dataclass; usable as a class decorator
    (``@register_model("mlp", options=MlpOptions)``) or a call (``register_model("mlp", MlpOptions, MLPTeamPolicy)``)."""
    if recurrent:
        raise ValueError(f"register_model({name!r}): recurrent models are not supported (no hidden state is "
                         "carried by the collector or PPO in this version)")
    if not dataclasses.is_dataclass(options):
        raise TypeError(f"register_model({name!r}): options must be a dataclass type, got {options!r}")

    def add(c: type[nn.Module]) -> type[nn.Module]:
        MODELS.add(name, ModelSpec(name, c, options))
        return c

    return add if cls is None else add(cls)


def unregister_model(name: str) -> None:
    """Remove a registration (tests that register a toy model clean up with this)."""
    MODELS.remove(name)


def registered_models() -> tuple[str, ...]:
    """The registered arch names, in alphabetical order (whichever module registered them, and when)."""
    return MODELS.names()


def model_spec(name: str) -> ModelSpec:
    """The registration of arch `name`; UnknownModelError naming the registered archs otherwise."""
    return MODELS.get(name)


def get_model(name: str) -> type[nn.Module]:
    return model_spec(name).cls
