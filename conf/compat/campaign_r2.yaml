# @package _global_
# +compat=campaign_r2: the training settings of the revision-2 campaign (experiments/laptop-r2, and its
# budget and servo-bound arms), trained before these keys had today's defaults. A run started at a later
# main with it joins that campaign's pools (the sweep refuses a run whose settings differ); resuming one
# of its runs needs nothing (the configuration comes from the checkpoint).
algo:                        # PPO settings
  truncation_bootstrap: after  # gamma V(s_t+1) at a truncated step (TorchRL's GAE; today's default: before)
  value_norm_clip: null      # standardised values and targets unclamped (today's default: 5, as rl_games)
  value_stats: returns       # the value statistics merge the return targets only (today's default: old values, then returns, as rl_games)
  smooth_clamp: false        # TorchRL's hard ratio clamp (today's default: rl_games' smooth_clamp, as the authors' yaml)
teams:                       # per-team settings
  ants:                      # the ants team
    mat:                     # MAT options
      obs_norm: true         # standardised observations (profile=authors today: raw, as the public MAT)
    mlp:                     # MLP options
      obs_clip: null         # no clamp (profile=authors today: 5, as rl_games)
  bugs:                      # the bugs team
    mat:                     # MAT options
      obs_norm: true         # standardised observations (profile=authors today: raw, as the public MAT)
    mlp:                     # MLP options
      obs_clip: null         # no clamp (profile=authors today: 5, as rl_games)
