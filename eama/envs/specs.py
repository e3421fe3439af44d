"""The layout of the arena's tensordicts (TorchRL's multi-agent convention, as VmasEnv's): the keys,
the specs that declare them, the observation tensordict written and the actions read back.

One sub-tensordict per team ("ants", "bugs"; its agents along its last batch dimension): observation,
action, reward, done, terminated, and the extras under (team, "info"): alive, rank, reward_<term>
(one scaled reward term each). Root: done, terminated, truncated, outcome, episode_step, physics_reset.
"""
from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded

from eama.envs.settings import TEAMS


def _flag(shape) -> Categorical:
    return Categorical(n=2, shape=shape, dtype=torch.bool)


INFO = "info"  # per-team sub-tensordict of extras (TorchRL's multi-agent convention, as VmasEnv's)
REWARD_PREFIX = "reward_"  # (team, "info", "reward_<term>"): one scaled reward term


def reward_term_key(team: str, term: str) -> tuple[str, str, str]:
    """Where the env writes one reward term: (team, "info", "reward_<term>")."""
    return (team, INFO, REWARD_PREFIX + term)


def reward_terms(td: TensorDictBase, team: str) -> dict[str, torch.Tensor]:
    """{term: [.., n, 1] tensor} of the scaled reward terms in `td` (a step's "next", or a batch's)."""
    info = td.get((team, INFO), None)
    if info is None:
        return {}
    return {k[len(REWARD_PREFIX):]: info.get(k) for k in info.keys() if k.startswith(REWARD_PREFIX)}


def arena_specs(B: int, D: int, team_sizes: dict[str, int], act_dims: dict[str, int],
                reward_scales: dict[str, dict]) -> tuple[Composite, Composite, Composite, Composite]:
    """(observation, action, reward, done) specs of `B` worlds: observations of `D` entries per agent,
    `act_dims[team]` actions per agent in [-1, 1], one reward_<term> extra per term of `reward_scales[team]`."""
    obs, act, rew, done = {}, {}, {}, {}
    for team in TEAMS:
        n = team_sizes[team]
        shape = (B, n)
        info = Composite(alive=_flag((B, n, 1)), rank=Unbounded((B, n, 1), dtype=torch.long),
                         **{REWARD_PREFIX + k: Unbounded((B, n, 1)) for k in reward_scales[team]}, shape=shape)
        obs[team] = Composite(observation=Unbounded((B, n, D)), info=info, shape=shape)
        act[team] = Composite(action=Bounded(-1.0, 1.0, (B, n, act_dims[team])), shape=shape)
        rew[team] = Composite(reward=Unbounded((B, n, 1)), shape=shape)
        done[team] = Composite(done=_flag((B, n, 1)), terminated=_flag((B, n, 1)), shape=shape)
    observation_spec = Composite(**obs, outcome=Unbounded((B, 1), dtype=torch.long),
                                 episode_step=Unbounded((B, 1), dtype=torch.long),
                                 physics_reset=_flag((B, 1)), shape=(B,))
    action_spec = Composite(**act, shape=(B,))
    reward_spec = Composite(**rew, shape=(B,))
    done_spec = Composite(**done, done=_flag((B, 1)), terminated=_flag((B, 1)), truncated=_flag((B, 1)),
                          shape=(B,))
    return observation_spec, action_spec, reward_spec, done_spec


def observation_td(obs: torch.Tensor, episode_step: torch.Tensor, physics_reset: torch.Tensor, alive: torch.Tensor,
                   rank: torch.Tensor, team_agents: dict[str, slice], reward_scales: dict[str, dict]) -> TensorDict:
    """The observation part of a step's tensordict: `obs` [B, A, D], `alive`, `rank` [B, A] in global
    agent order (`team_agents[team]`: a team's slice of it), reward terms zero; outcome 0."""
    B, dev = obs.shape[0], obs.device
    td = TensorDict({"episode_step": episode_step[:, None].clone(), "physics_reset": physics_reset[:, None],
                     "outcome": torch.zeros(B, 1, dtype=torch.long, device=dev)}, batch_size=[B])
    for team in TEAMS:
        sl = team_agents[team]
        n = sl.stop - sl.start
        info = {"alive": alive[:, sl, None].clone(), "rank": rank[:, sl, None].clone(),
                **{REWARD_PREFIX + k: torch.zeros(B, n, 1, device=dev) for k in reward_scales[team]}}
        td[team] = TensorDict({"observation": obs[:, sl], INFO: TensorDict(info, batch_size=[B, n])},
                              batch_size=[B, n])
    return td


def team_action(tensordict: TensorDictBase, team: str, expected: tuple[int, int, int]) -> torch.Tensor:
    """(team, "action") of `tensordict`, checked: present, of shape `expected` (B, n, act_dim), floating
    point and finite (KeyError, ValueError or TypeError naming the key otherwise)."""
    key = (team, "action")
    action = tensordict.get(key, None)
    if action is None:
        raise KeyError(f"missing action {key}; expected a tensor of shape {expected}")
    if tuple(action.shape) != expected:
        raise ValueError(f"action {key} has shape {tuple(action.shape)}; expected {expected}")
    if not action.is_floating_point():
        raise TypeError(f"action {key} has dtype {action.dtype}; expected a floating-point tensor")
    if not torch.isfinite(action).all():
        bad = (~torch.isfinite(action)).reshape(expected[0], -1).any(-1).nonzero().squeeze(-1)
        raise ValueError(f"action {key} holds NaN/inf in env(s) {bad[:8].tolist()}; actions must be finite")
    return action
