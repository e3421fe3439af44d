"""How large the arena's rewards are under uniformly random actions: per team, the dense per-step
reward of live agent-steps (the rank term left out), the rank rewards paid, and each agent's episode
return (counted once, at its own end). docs/outside-trainers.md quotes its default run.

    python experiments/examples/reward_scale.py scenario=2a1b num_envs=16 seed=0
"""
from __future__ import annotations

import sys

import torch
from torchrl.envs import RewardSum, TransformedEnv

from eama.envs import make_env, reward_terms
from eama.envs.marl import MASK, EliminationMask
from eama.utils.cli import parse_overrides, require  # the package's key=value convention

DEFAULTS = {"scenario": "2a1b", "profile": "authors", "num_envs": 16, "seed": 0, "episode_steps": 0}  # 0: the profile's T


def measure(scenario: str, profile: str, num_envs: int, seed: int, episode_steps: int = 0) -> dict[str, dict[str, list[float]]]:
    """T steps of every world under uniform random actions (each world ends one episode or more);
    per team: dense, rank and return samples of the agent-episodes that ended."""
    steps = {"arena__episode_steps": episode_steps} if episode_steps else {}
    base = make_env(scenario, num_envs=num_envs, seed=seed, profile=profile, **steps)
    rewards = [(g, "reward") for g in base.group_map]
    env = TransformedEnv(base, EliminationMask())
    env.append_transform(RewardSum(in_keys=rewards, reset_keys=["_reset"] * len(rewards)))
    torch.manual_seed(seed)
    data = env.rollout(base.cfg.arena.episode_steps, break_when_any_done=False)  # every world reaches an end by T
    out = {}
    for g in base.group_map:
        live = data[g, MASK]
        terms = reward_terms(data["next"], g)
        rank = terms.pop("rank", torch.zeros_like(live, dtype=torch.float32))
        dense = sum(terms.values())
        ends = live & data["next", g, "done"]
        out[g] = {"dense": dense[live].tolist(), "rank": rank[ends].tolist(),
                  "return": data["next", g, "episode_reward"][ends].tolist()}
    return out


def summary(samples: list[float]) -> str:
    t = torch.tensor(samples)
    q = torch.quantile(t, torch.tensor([0.05, 0.5, 0.95])).tolist() if t.numel() else [float("nan")] * 3
    return f"n={t.numel()} mean={t.mean():.4g} p5={q[0]:.4g} median={q[1]:.4g} p95={q[2]:.4g} min={t.min():.4g} max={t.max():.4g}"


def main(argv: list[str]) -> None:
    if argv and argv[0] in ("-h", "--help"):
        print(__doc__.strip() + "\n\noptions (key=value):\n" + "\n".join(f"  {k}={v}" for k, v in DEFAULTS.items()))
        return
    args = parse_overrides(argv, DEFAULTS, prog="reward_scale")
    require("reward_scale", args, minimum={"num_envs": 1, "episode_steps": 0})
    for team, parts in measure(**args).items():
        for name, samples in parts.items():
            print(f"{team} {name}: {summary(samples)}")


if __name__ == "__main__":
    main(sys.argv[1:])
