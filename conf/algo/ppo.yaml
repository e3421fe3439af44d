# PPO (TorchRL ClipPPOLoss + GAE), one loss and one Adam per team; defaults from paper Table 1.
name: ppo                    # algorithm
lr: 3.0e-4                   # Adam learning rate (Table 1; Section 5.1 says 1e-4: algo.lr=1e-4)
gamma: 0.99                  # discount
lmbda: 0.95                  # GAE lambda
clip_epsilon: 0.2            # PPO ratio clip (also the value clip when clip_value=true)
entropy_coeff: 0.0           # entropy bonus coefficient
critic_coeff: 2.0            # value-loss coefficient
max_grad_norm: 1.0           # gradient-norm clip per team
horizon: 64                  # env steps per env per epoch (frames per batch = num_envs * horizon)
mini_epochs: 4               # passes over each batch
minibatch_size: 1024         # env-steps per minibatch; each carries all of a team's agents (Table 1: 1024 x agentNum samples)
kl_threshold: 0.008          # adaptive lr target KL: lr/1.5 above 2x, lr*1.5 below 0.5x (rl_games rule)
lr_schedule: adaptive        # adaptive | fixed
lr_min: 1.0e-6               # adaptive lr floor
lr_max: 1.0e-2               # adaptive lr ceiling
normalize_advantage: true    # standardise advantages over the whole batch's live agent-steps
value_norm: true             # critic predicts returns standardised by running statistics
value_norm_clip: 5.0         # standardised return targets and critic values clamped to +-this (rl_games' RunningMeanStd, what the authors ran); null: no clamp (eama's until 2026-12-24, and what a stored config without this key ran)
value_stats: values_and_returns # what the value normaliser's statistics merge each batch: values_and_returns = the batch's old values, then its return targets, each standardised after its own merge (rl_games' prepare_dataset, what the authors ran); returns = the targets only (eama's until 2026-12-25, and what a stored config without this key ran)
smooth_clamp: true           # the clipped surrogate's ratio through rl_games' smooth_clamp (a sigmoid from 1 - clip_epsilon to 1 + clip_epsilon, slope 1 at 1; the authors' yaml: use_smooth_clamp: True); false: TorchRL's hard clamp (eama's until 2026-12-25, and what a stored config without this key ran)
clip_value: true             # PPO-style clipped value loss (in normalised units)
loss_critic_type: l2         # l2 | l1 | smooth_l1
truncation_bootstrap: before # value added at a truncated step (the ring's end in authors, a diverged world): before = gamma V(s_t) (rl_games value_bootstrap, what the authors ran), after = gamma V(s_t+1) (TorchRL's GAE; eama's until 2026-12-24, and what a stored config without this key ran)
reward_scale: 1.0            # rewards x this before GAE (rl_games scale_value; the authors ran 0.01: no effect with value and advantage normalisation, docs/environment.md)
