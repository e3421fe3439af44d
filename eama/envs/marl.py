"""TorchRL multi-agent pieces for outside trainers: a transform that masks eliminated agents.

The arena keeps TorchRL's multi-agent layout: one group per team (`env.group_map`), each group a
sub-tensordict with the agents along its last batch dimension, holding `observation`, `action`,
`reward`, `done`, `terminated`, and the extras under `(team, "info")` (alive, rank, reward_<term>).

An eliminated agent stays in its group (the group's shape never changes), but its steps after the
elimination are no experience: its actions are ignored and its reward is zero. What an outside
PPO can use to stop learning from them:

- **its per-agent done/terminated**: GAE (TorchRL's, as BenchMARL's MAPPO runs it on
  `(group, "done")`/`(group, "terminated")`) never crosses a step whose next terminated flag is
  True and bootstraps zero there. `EliminationMask` keeps an agent's done and terminated True
  and its reward 0 on every step that starts with it eliminated (the arena already does so; the
  transform guarantees it whatever reward transforms come before it). The value target of such a
  step is 0 and its advantage 0 - V(s), which the critic drives to 0: they stop steering the
  policy, but still cost minibatch weight and gradient noise.
- **a loss mask**: `EliminationMask` writes `(team, "mask")` (bool, [.., n, 1]): True while the
  agent is in play at the step's start (the step in which it is eliminated included, as
  `(team, "info", "alive")`). A TorchRL loss ignores the masked agent-steps in every term when told
  to: `loss.loss_mask_key = (team, "mask")` (`mask_loss` below; torchrl >= 0.15 LossModule). The
  name is the convention of TorchRL's PettingZooEnv (`use_mask=True`) for agents not acting.
  BenchMARL 1.5.2 builds its losses without a mask; set it on `experiment.losses[group]` after the
  experiment is built (`mask_benchmarl_losses`).

eama's own trainer (eama/algo/ppo.py) masks its losses with `(team, "info", "alive")` directly.
"""
from __future__ import annotations

from collections.abc import Iterable

import torch
from tensordict import TensorDictBase
from torchrl.envs import Transform

from eama.envs.specs import INFO

MASK = "mask"


class EliminationMask(Transform):
    """Writes `(group, "mask")` = the agent is in play (from `(group, "info", "alive")`) on reset and
    step, and zeroes the reward and sets done/terminated of every agent whose step starts with it
    eliminated (per the input's `(group, "mask")`, else its `(group, "info", "alive")`; a step from
    bare actions is left as the env made it). `groups`: the env's groups (default: its `group_map`'s)."""

    def __init__(self, groups: Iterable[str] | None = None) -> None:
        super().__init__(in_keys=[], out_keys=[])
        self._groups = None if groups is None else tuple(groups)

    @property
    def groups(self) -> tuple[str, ...]:
        if self._groups is None:
            parent = self.parent
            if parent is None:
                raise RuntimeError("EliminationMask: pass groups= or append the transform to an env with a group_map")
            self._groups = tuple(parent.base_env.group_map)
        return self._groups

    def _write_mask(self, td: TensorDictBase) -> TensorDictBase:
        for g in self.groups:
            td.set((g, MASK), td.get((g, INFO, "alive")).bool().clone())
        return td

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._write_mask(tensordict_reset)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        for g in self.groups:
            was = tensordict.get((g, MASK), None)
            if was is None:
                was = tensordict.get((g, INFO, "alive"), None)
            if was is None:  # a step from bare actions: nothing says who was in play
                continue
            gone = ~was.bool()
            reward = next_tensordict.get((g, "reward"))
            next_tensordict.set((g, "reward"), torch.where(gone, torch.zeros_like(reward), reward))
            for key in ("done", "terminated"):
                next_tensordict.set((g, key), next_tensordict.get((g, key)) | gone)
        return self._write_mask(next_tensordict)

    def transform_observation_spec(self, observation_spec):
        for g in self.groups:
            observation_spec[g][MASK] = observation_spec[g, INFO, "alive"].clone()
        return observation_spec


def mask_loss(loss, group: str):
    """Make a TorchRL loss module average over `group`'s live agent-steps only (`(group, "mask")`).

    Raises where the mask cannot apply: a loss class without `loss_mask_key` (torchrl < 0.15, where
    setting it would change nothing), and, at each call, an input without the mask entry (a loss
    skips a missing mask silently)."""
    if not isinstance(getattr(type(loss), "loss_mask_key", None), property):
        raise TypeError(f"mask_loss: {type(loss).__name__} takes no loss mask under torchrl {_version('torchrl')}"
                        f" (benchmarl {_version('benchmarl')}); masks need torchrl>=0.15 (constraints.txt): "
                        "see docs/outside-trainers.md")
    loss.loss_mask_key = (group, MASK)
    if not getattr(loss, "_eama_mask_hook", False):
        loss.register_forward_pre_hook(_require_mask)
        loss._eama_mask_hook = True
    return loss


def _require_mask(loss, args) -> None:
    td = args[0] if args and isinstance(args[0], TensorDictBase) else None
    if td is not None and td.get(loss.loss_mask_key, None) is None:
        raise KeyError(f"{type(loss).__name__}: its input has no {loss.loss_mask_key} entry to mask with; "
                       "append eama.envs.marl.EliminationMask to the env")


def _version(package: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:
        return "not installed"


def mask_benchmarl_losses(experiment) -> None:
    """Mask every group's loss of a built BenchMARL `Experiment` on the arena (see the module doc)."""
    for group, loss in experiment.losses.items():
        mask_loss(loss, group)


__all__ = ["EliminationMask", "MASK", "mask_loss", "mask_benchmarl_losses"]
