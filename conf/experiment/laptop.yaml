# @package _global_
# The main job (`make train`): a complete two-stage curriculum on 2 CPU cores in about half an hour (README).
experiment: laptop           # preset name (run-folder prefix)
collector:                   # data collection
  num_envs: 64               # 64 envs x 64 steps = 4096 frames per epoch
algo:                        # PPO settings (conf/algo/ppo.yaml)
  minibatch_size: 1024       # 4 minibatches per mini-epoch
train:                       # loop length and threads
  epochs: 800                # 400 stage-1 + 400 stage-2 epochs (3.3M frames; 2a1b MAT on 2 cores: README)
  checkpoint_every: 25       # checkpoint cadence
eval:                        # deterministic evaluation
  episodes: 16               # deterministic episodes after each stage
  num_envs: 16               # evaluation envs
