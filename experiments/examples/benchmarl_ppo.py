"""BenchMARL 1.5.2's MAPPO or IPPO on the arena, one group per team (docs/outside-trainers.md).

    make benchmarl                      # once: BenchMARL alone, next to eama's pinned torch/torchrl
    .venv/bin/python experiments/examples/benchmarl_ppo.py algo=mappo scenario=2a1b frames=3000000 out=runs/bm
    .venv/bin/python experiments/examples/benchmarl_ppo.py --help

BenchMARL's defaults, changed only where the arena or this install needs it: no evaluation video
unless `video=true` (its CSV logger writes MP4 through torchcodec and FFmpeg, which eama does not
install; checked before training, not at the first evaluation), the CSV logger only (its default
adds wandb, which needs an account), rewards x `reward_scale` (its PPO normalises neither
advantages nor values, and the rank reward is +-2000), and the losses masked to live agent-steps
(`mask_benchmarl_losses`). Logs and CSVs go under `out`.
"""
from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from eama.envs.benchmarl_task import sumo_task  # first: it gives torchrl the collector name BenchMARL imports

# isort: split
from benchmarl.algorithms import IppoConfig, MappoConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig

from eama.envs.marl import mask_benchmarl_losses
from eama.utils.cli import parse_overrides, require  # the package's key=value convention

ALGOS = {"mappo": MappoConfig, "ippo": IppoConfig}


@dataclass
class Config:
    algo: str = "mappo"
    scenario: str = "2a1b"
    profile: str = "authors"
    episode_steps: int = 1000       # the arena's T (both profiles)
    frames: int = 3_000_000         # BenchMARL's max_n_frames
    frames_per_batch: int = 6000    # BenchMARL's on-policy defaults from here on
    n_envs: int = 10
    minibatch_iters: int = 45
    minibatch_size: int = 400
    evaluation_interval: int = 120_000
    evaluation_episodes: int = 10
    reward_scale: float = 1e-3
    seed: int = 0
    video: bool = False             # evaluation videos: needs torchcodec + FFmpeg (docs/outside-trainers.md)
    out: str = "runs/benchmarl"


def video_missing() -> str | None:
    """Why BenchMARL's MP4 writer would fail here (None: it can write), asked before training starts."""
    try:
        from torchcodec.encoders import VideoEncoder  # noqa: F401
    except (ImportError, OSError, RuntimeError) as err:  # torchcodec absent, or its FFmpeg/CUDA libraries
        return f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
    return None


def build(cfg: Config) -> Experiment:
    """A BenchMARL Experiment on the arena, losses masked; `run()` trains it."""
    if cfg.video and (why := video_missing()):
        raise SystemExit(f"benchmarl_ppo: video=true needs torchcodec with FFmpeg's libraries ({why}); "
                         "see docs/outside-trainers.md, or video=false")
    exp_cfg = ExperimentConfig.get_from_yaml()
    exp_cfg.render = cfg.video   # BenchMARL's video logger needs torchcodec + FFmpeg (not eama dependencies)
    exp_cfg.loggers = ["csv"]    # the default adds wandb (an account; online)
    exp_cfg.max_n_frames, exp_cfg.max_n_iters = cfg.frames, None
    exp_cfg.on_policy_collected_frames_per_batch, exp_cfg.on_policy_n_envs_per_worker = cfg.frames_per_batch, cfg.n_envs
    exp_cfg.on_policy_n_minibatch_iters, exp_cfg.on_policy_minibatch_size = cfg.minibatch_iters, cfg.minibatch_size
    exp_cfg.evaluation_interval, exp_cfg.evaluation_episodes = cfg.evaluation_interval, cfg.evaluation_episodes
    Path(cfg.out).mkdir(parents=True, exist_ok=True)
    exp_cfg.save_folder = str(Path(cfg.out).resolve())
    task = sumo_task(cfg.scenario, profile=cfg.profile, arena__episode_steps=cfg.episode_steps,
                     reward_scale=cfg.reward_scale)
    exp = Experiment(task=task, algorithm_config=ALGOS[cfg.algo].get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
                     critic_model_config=MlpConfig.get_from_yaml(), seed=cfg.seed, config=exp_cfg)
    mask_benchmarl_losses(exp)
    return exp


COUNTS = ("episode_steps", "frames", "frames_per_batch", "n_envs", "minibatch_iters", "minibatch_size",
          "evaluation_interval", "evaluation_episodes")  # options that must be >= 1


def parse(argv: list[str]) -> Config:
    """`key=value` options over Config's fields (typed by their defaults); a one-line SystemExit otherwise."""
    args = parse_overrides(argv, asdict(Config()), prog="benchmarl_ppo")
    require("benchmarl_ppo", args, minimum=dict.fromkeys(COUNTS, 1), choices={"algo": list(ALGOS)})
    if not (math.isfinite(args["reward_scale"]) and args["reward_scale"] > 0):
        raise SystemExit(f"benchmarl_ppo: reward_scale={args['reward_scale']} must be positive and finite")
    return Config(**args)


def main(argv: list[str]) -> None:
    if argv and argv[0] in ("-h", "--help"):
        print(__doc__.strip() + "\n\noptions (key=value):\n" + "\n".join(f"  {k}={v}" for k, v in asdict(Config()).items()))
        return
    build(parse(argv)).run()


if __name__ == "__main__":
    main(sys.argv[1:])
