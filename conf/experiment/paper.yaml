# @package _global_
# The paper's scale (Section 5.1, Table 1): 1024 envs x 64 = 65,536 frames per epoch, 1000 + 1000 epochs.
experiment: paper            # preset name
collector:                   # data collection
  num_envs: 1024             # Table 1
algo:                        # PPO settings (conf/algo/ppo.yaml)
  minibatch_size: 1024       # Table 1: 1024 x agentNum agent-samples = 1024 env-steps
train:                       # loop length and threads
  epochs: 2000               # 1000 stage-1 + 1000 stage-2 (or 2000 composite)
  checkpoint_every: 50       # checkpoint cadence
eval:                        # deterministic evaluation
  episodes: 64               # deterministic episodes after each stage
  num_envs: 64               # evaluation envs
