# @package _global_
# Seconds-long run for tests and CI: tiny batch, two epochs (one per curriculum stage).
experiment: smoke            # preset name
collector:
  num_envs: 4                # 4 envs
algo:
  horizon: 8                 # 8 steps per env per epoch = 32 frames
  minibatch_size: 16         # 2 minibatches per mini-epoch
  mini_epochs: 2             # 2 passes
train:
  epochs: 2                  # one epoch per curriculum stage
  checkpoint_every: 1        # checkpoint every epoch (exercises the writer)
eval:
  episodes: 0                # no evaluation (episodes are long); tests call evaluation directly
  num_envs: 2                # evaluation envs if enabled
  video: false               # no rendering
logger:
  wandb: false               # no wandb in tests
  progress_bar: false        # quiet
