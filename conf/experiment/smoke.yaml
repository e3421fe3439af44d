# @package _global_
# Seconds-long run for tests and CI: tiny batch, two epochs (one per curriculum stage).
experiment: smoke            # preset name
collector:                   # data collection
  num_envs: 4                # 4 envs
algo:                        # PPO settings (conf/algo/ppo.yaml)
  horizon: 8                 # 8 steps per env per epoch = 32 frames
  minibatch_size: 16         # 2 minibatches per mini-epoch
  mini_epochs: 2             # 2 passes
train:                       # loop length and threads
  epochs: 2                  # one epoch per curriculum stage
  checkpoint_every: 1        # checkpoint every epoch (exercises the writer)
env:                         # the arena's settings that differ from its profile (eama.envs.config.EnvConfig)
  arena:                     # ring and episode rules (ArenaConfig)
    episode_steps: 16        # 16-step episodes so resets, outcomes and evaluation all happen within seconds
eval:                        # deterministic evaluation
  episodes: 2                # deterministic episodes after each stage
  num_envs: 2                # evaluation envs
  video: false               # no rendering
logger:                      # logging
  wandb: false               # no wandb in tests
  progress_bar: false        # quiet
