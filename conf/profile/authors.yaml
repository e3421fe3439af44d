# @package _global_
# profile=authors (default): the arena the paper's authors trained on, from their public task code
# (eama.envs.profiles, docs/environment.md), and their MLP baseline: rl_games actor_critic with one
# shared [256, 128, 64] ELU trunk, linear action and value heads, state-independent log-std
# initialised to 0 (std 1), its rl_games input normaliser clamped to +-5; and their MAT, which feeds raw
# observations to its encoder (the normaliser it builds is never applied). Only what differs from the
# options' defaults (MlpOptions in eama/models/mlp.py, MatOptions in eama/models/mat.py) is set.
profile: authors             # arena profile passed to eama.envs.make_env
teams:                       # per-team settings
  ants:                      # the ants team
    mlp:                     # MLP baseline of this profile
      hidden: [256, 128, 64] # rl_games network.mlp.units
      shared_trunk: true     # separate: False
      std_init: 1.0          # sigma_init const 0 on the log-std
      obs_clip: 5.0          # rl_games RunningMeanStd clamps the normalised input to [-5, 5]
    mat:                     # MAT of this profile
      obs_norm: false        # ma_transformer.py passes raw obs to its Encoder (running_mean_std built, never applied)
  bugs:                      # the bugs team
    mlp:                     # MLP baseline of this profile
      hidden: [256, 128, 64] # rl_games network.mlp.units
      shared_trunk: true     # separate: False
      std_init: 1.0          # sigma_init const 0 on the log-std
      obs_clip: 5.0          # rl_games RunningMeanStd clamps the normalised input to [-5, 5]
    mat:                     # MAT of this profile
      obs_norm: false        # ma_transformer.py passes raw obs to its Encoder (running_mean_std built, never applied)
