"""The team-learner registry: how a team learns from a collected batch, by name (`algo.name`).

    @register_learner("ppo")
    class TeamPPO: ...

A module in eama/algo/ registers its learner when imported; `registered_learners()`,
`learner_class()` and `make_learner()` import every module of the package first, so a new file
there is picked up with no other edit (outside the package, a plugin module does it:
`python -m eama.train plugins=[my_pkg.my_learner]`). `algo=<name>` picks one (the algo group,
conf/algo/<name>.yaml, sets `name: <name>`); each team gets its own instance. A checkpoint's
config names its learner (`algo.name`; "ppo", the default, in every checkpoint written before this
registry).

The team-learner contract (what eama.training.experiment calls; tests/test_learners.py checks it for every
registered learner):

- ``cls(policy, algo, lr=None, frozen=False)``. ``policy``: the team's ``eama.models.TeamPolicy``
  (``.team``; ``.model``, the nn.Module the collector acts with, keeping the team-model contract of
  eama/models/registry.py; ``.actor``, a TensorDictModule with ``get_dist``; ``.critic``).
  ``algo``: the run's ``eama.schema.config.AlgoConfig`` (the ``algo.*`` block: its fields are the options
  a learner reads; ``algo.horizon`` also sizes the batch). ``lr``: the team's learning rate
  (None: ``algo.lr``). ``frozen``: True for a team that must never change.
- Attributes ``team``, ``frozen`` (bool) and ``lr`` (the current learning rate, named in errors).
- ``prepare(data) -> {name: float}`` then ``train(data) -> {name: float}``, once per batch, for a
  team that is not frozen; every team's ``prepare`` runs before any team's ``train``, so each sees
  the batch as collected (PPO computes its advantages there). ``data``: the collected batch, a
  TensorDict [num_envs, horizon] keyed per team: (team, "observation"), (team, "action"),
  (team, "action_log_prob"), (team, "state_value"), (team, "info", "alive"),
  ("next", team, "reward" | "done" | "terminated" | "observation") and ("next", "done" |
  "terminated") at the root. Both teams learn from this one batch: a learner writes only under
  its own team's keys. ``train`` updates ``policy.model``'s parameters in place (the collector
  acts with the same module) and must leave them finite (the loop stops with TrainingError
  otherwise). The metrics are logged as ``train/<team>/<name>``; the loop adds
  ``time/advantages_s`` (every team's prepare) and ``time/<team>/update_s`` (its train).
- ``reset_optimizer()``: a fresh start (optimiser state, learning rate, running statistics) when
  the team's reward changes at a curriculum phase (``curriculum.reset_optimizer=true``).
- ``state_dict() -> dict`` and ``load_state_dict(entry)``: what a resume needs beyond the model's
  weights. Tensors and plain data only (checkpoints load with weights_only), stored flat in the
  team's checkpoint entry beside its "arch", "model_kwargs", "model_state", "init_model_state",
  "frozen" and "stage" (so its keys must be others); ``load_state_dict`` gets that entry back.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from eama.utils import faults
from eama.utils.registry import Registry

ENTRY_KEYS = frozenset({"arch", "model_kwargs", "model_state", "init_model_state", "frozen", "stage"})


class UnknownLearnerError(ValueError):
    """A learner name that no learner registered."""


@dataclass(frozen=True)
class LearnerSpec:
    name: str
    cls: type


LEARNERS = Registry("learner", __name__.rpartition(".")[0], Path(__file__).parent, UnknownLearnerError, key="algo.name=")


def register_learner(name: str, cls: type | None = None) -> Callable | type:
    """Register `cls` as learner `name`: a class decorator (``@register_learner("ppo")``) or a call
    (``register_learner("ppo", TeamPPO)``)."""

    def add(c: type) -> type:
        LEARNERS.add(name, LearnerSpec(name, c))
        return c

    return add if cls is None else add(cls)


def unregister_learner(name: str) -> None:
    """Remove a registration."""
    LEARNERS.remove(name)


def registered_learners() -> tuple[str, ...]:
    """The registered learner names, in alphabetical order."""
    return LEARNERS.names()


def learner_class(name: str) -> type:
    """The class of learner `name`; UnknownLearnerError naming the registered ones otherwise."""
    return LEARNERS.get(name).cls


def make_learner(name: str, policy: Any, algo: Any, lr: float | None = None, frozen: bool = False) -> Any:
    """One team's learner `name` (the contract above)."""
    return learner_class(name)(policy, algo, lr=lr, frozen=frozen)


def learner_state(learner: Any) -> dict:
    """`learner.state_dict()`, checked: a key that would overwrite the checkpoint entry's own is an error."""
    state = learner.state_dict()
    clash = sorted(ENTRY_KEYS & set(state))
    if clash:
        raise ValueError(f"{type(learner).__name__}.state_dict() holds {clash}, keys of the checkpoint's team entry; "
                         f"name them otherwise (the entry's own keys: {sorted(ENTRY_KEYS)})")
    return state


def learner_step(learners: dict[str, Any], data: Any) -> dict[str, Any]:
    """Every non-frozen team's prepare, then every one's train, on the same batch. Returns metrics
    by name: train/<team>/<name>, time/advantages_s (all prepare calls), time/<team>/update_s.

    A frozen team is left untouched: no prepare (PPO's would update its return statistics, which
    its checkpoint saves, and cost a critic pass), no train."""
    metrics: dict[str, Any] = {}
    t0 = time.perf_counter()
    for team, learner in learners.items():
        if not learner.frozen:
            metrics.update({f"train/{team}/{k}": v for k, v in learner.prepare(data).items()})
    metrics["time/advantages_s"] = time.perf_counter() - t0
    for team, learner in learners.items():
        if learner.frozen:
            continue
        t0 = time.perf_counter()
        metrics.update({f"train/{team}/{k}": v for k, v in learner.train(data).items()})
        metrics[f"time/{team}/update_s"] = time.perf_counter() - t0
        faults.point("update")  # test hook (EAMA_FAULT=update:epoch=N): a kill between the teams' updates
    return metrics


__all__ = ["ENTRY_KEYS", "LEARNERS", "LearnerSpec", "UnknownLearnerError", "learner_class", "learner_state", "learner_step", "make_learner",
           "register_learner", "registered_learners", "unregister_learner"]
