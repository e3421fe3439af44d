"""Two-team PPO on the arena from TorchRL pieces: a Collector, one ClipPPOLoss + GAE per team.

    python experiments/examples/two_team_ppo.py scenario=2a1b iters=50 num_envs=16
    python experiments/examples/two_team_ppo.py --help

TorchRL's multi-agent PPO tutorial, adapted to two learning teams (docs/outside-trainers.md lists
the changes): one group per team (`env.group_map`), each with its own actor, critic, loss and
optimiser; the advantage and value target written under the team (`(team, "advantage")`), since
two groups of different sizes cannot share one root key; the per-agent dones left as the arena
sets them (an eliminated agent is done from its elimination on; copying the root done over them,
as the tutorial does for its single-group env, would erase that); the losses masked to live
agent-steps (`eama.envs.marl.mask_loss`); and each agent's episode return counted once, at the
step its episode ends (`finished_returns`), where the tutorial's `episode_reward[done]` would
count an eliminated agent again at every later step.
"""
from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs import Compose, RewardScaling, RewardSum, TransformedEnv
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from eama.envs import make_env
from eama.envs.marl import MASK, EliminationMask, mask_loss
from eama.utils.cli import parse_overrides, require  # the package's key=value convention


@dataclass
class Config:
    scenario: str = "2a1b"
    profile: str = "authors"
    num_envs: int = 16
    episode_steps: int = 200        # the arena's T (1000 in both profiles): short episodes learn faster
    steps_per_batch: int = 100      # collected frames per iteration = num_envs * steps_per_batch
    iters: int = 50
    epochs: int = 4                 # PPO passes over each batch
    minibatches: int = 4
    lr: float = 3e-4
    gamma: float = 0.99
    lmbda: float = 0.95
    clip: float = 0.2
    entropy_coef: float = 1e-3
    max_grad_norm: float = 1.0
    hidden: int = 64
    centralised_critic: bool = True  # MAPPO (True) or IPPO (False)
    reward_scale: float = 1e-3      # the composite rank reward is +-2000 (docs/outside-trainers.md); this loss normalises nothing
    seed: int = 0


def build_env(cfg: Config):
    """The arena with the elimination mask, per-team episode returns (arena units), scaled rewards for the losses."""
    base = make_env(cfg.scenario, num_envs=cfg.num_envs, seed=cfg.seed, profile=cfg.profile,
                    arena__episode_steps=cfg.episode_steps)
    rewards = [(g, "reward") for g in base.group_map]
    return TransformedEnv(base, Compose(
        EliminationMask(),  # first: zero rewards and done flags of eliminated agents, (team, "mask")
        RewardSum(in_keys=rewards, reset_keys=["_reset"] * len(rewards)),  # a world resets both teams (root _reset)
        RewardScaling(loc=0.0, scale=cfg.reward_scale, in_keys=rewards)))


@dataclass
class Team:
    group: str
    actor: ProbabilisticActor
    loss: ClipPPOLoss
    optim: torch.optim.Optimizer


def build_team(env, group: str, cfg: Config) -> Team:
    n = len(env.group_map[group])
    obs = env.full_observation_spec[group, "observation"].shape[-1]
    act = env.full_action_spec[group, "action"]
    net = torch.nn.Sequential(
        MultiAgentMLP(obs, 2 * act.shape[-1], n, centralized=False, share_params=True, depth=2, num_cells=cfg.hidden,
                      activation_class=torch.nn.Tanh),
        NormalParamExtractor())
    actor = ProbabilisticActor(
        TensorDictModule(net, in_keys=[(group, "observation")], out_keys=[(group, "loc"), (group, "scale")]),
        spec=act, in_keys=[(group, "loc"), (group, "scale")], out_keys=[(group, "action")],
        distribution_class=TanhNormal, distribution_kwargs={"low": act.space.low, "high": act.space.high},
        return_log_prob=True, log_prob_key=(group, "log_prob"))
    critic = ValueOperator(
        MultiAgentMLP(obs, 1, n, centralized=cfg.centralised_critic, share_params=True, depth=2, num_cells=cfg.hidden,
                      activation_class=torch.nn.Tanh),
        in_keys=[(group, "observation")], out_keys=[(group, "state_value")])
    # normalize_advantage would take its statistics over dead agent-steps too: off
    loss = ClipPPOLoss(actor, critic, clip_epsilon=cfg.clip, entropy_coeff=cfg.entropy_coef, normalize_advantage=False)
    loss.set_keys(reward=(group, "reward"), action=(group, "action"), sample_log_prob=(group, "log_prob"),
                  value=(group, "state_value"), done=(group, "done"), terminated=(group, "terminated"),
                  advantage=(group, "advantage"), value_target=(group, "value_target"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=cfg.gamma, lmbda=cfg.lmbda)
    mask_loss(loss, group)
    return Team(group, actor, loss, torch.optim.Adam(loss.parameters(), lr=cfg.lr))


def finished_returns(data: TensorDictBase, group: str) -> torch.Tensor:
    """Each agent's episode return, once per episode: at the step that ends it for that agent (its
    elimination, or the episode's end), i.e. an agent-step in play at its start whose next done is True."""
    ends = data[group, MASK] & data["next", group, "done"]
    return data["next", group, "episode_reward"][ends]


def add_advantages(teams: list[Team], data: TensorDictBase) -> None:
    """GAE per team over its own per-agent dones, into (team, "advantage") / (team, "value_target")."""
    with torch.no_grad():
        for t in teams:
            t.loss.value_estimator(data, params=t.loss.critic_network_params,
                                   target_params=t.loss.target_critic_network_params)


def ppo_update(teams: list[Team], data: TensorDictBase, cfg: Config, gen: torch.Generator) -> dict[str, float]:
    """`cfg.epochs` passes of minibatch PPO for every team; the last minibatch's losses per team."""
    flat = data.reshape(-1)
    last: dict[str, float] = {}
    for _ in range(cfg.epochs):
        for idx in torch.randperm(flat.shape[0], generator=gen).chunk(cfg.minibatches):
            mb = flat[idx]
            for t in teams:
                vals = t.loss(mb)
                total = vals["loss_objective"] + vals["loss_critic"] + vals["loss_entropy"]
                t.optim.zero_grad()
                total.backward()
                torch.nn.utils.clip_grad_norm_(t.loss.parameters(), cfg.max_grad_norm)
                t.optim.step()
                last.update({f"{t.group}/{k}": float(vals[k].detach()) for k in ("loss_objective", "loss_critic", "loss_entropy")})
    return last


def train(cfg: Config) -> list[dict[str, float]]:
    """Train both teams; one metrics row per iteration (returns in arena units, over agents whose episode ended)."""
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    env = build_env(cfg)
    teams = [build_team(env, g, cfg) for g in env.group_map]
    frames = cfg.num_envs * cfg.steps_per_batch
    collector = Collector(env, TensorDictSequential(*[t.actor for t in teams]), frames_per_batch=frames,
                          total_frames=frames * cfg.iters)
    rows = []
    try:
        for it, data in enumerate(collector):
            add_advantages(teams, data)
            row = {"iter": it, "frames": (it + 1) * frames, **ppo_update(teams, data, cfg, gen)}
            for t in teams:
                ret = finished_returns(data, t.group)
                row[f"{t.group}/agent_episodes"] = ret.numel()
                row[f"{t.group}/return_mean"] = float(ret.mean()) if ret.numel() else math.nan
                row[f"{t.group}/live_fraction"] = float(data[t.group, MASK].float().mean())
            rows.append(row)
            print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()), flush=True)
    finally:
        collector.shutdown()
    return rows


COUNTS = ("num_envs", "episode_steps", "steps_per_batch", "iters", "epochs", "minibatches", "hidden")  # options that must be >= 1
RATES = ("lr", "gamma", "lmbda", "clip", "max_grad_norm", "reward_scale")  # options that must be positive and finite


def parse(argv: list[str]) -> Config:
    """`key=value` options over Config's fields (typed by their defaults); a one-line SystemExit otherwise."""
    args = parse_overrides(argv, asdict(Config()), prog="two_team_ppo")
    require("two_team_ppo", args, minimum=dict.fromkeys(COUNTS, 1))
    bad = [f"{k}={args[k]}" for k in RATES if not (math.isfinite(args[k]) and args[k] > 0)]
    if bad:
        raise SystemExit(f"two_team_ppo: {', '.join(bad)} must be positive and finite")
    return Config(**args)


def main(argv: list[str]) -> None:
    if argv and argv[0] in ("-h", "--help"):
        print(__doc__.strip() + "\n\noptions (key=value):\n" + "\n".join(f"  {k}={v}" for k, v in asdict(Config()).items()))
        return
    train(parse(argv))


if __name__ == "__main__":
    main(sys.argv[1:])
