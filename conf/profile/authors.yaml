# @package _global_
# profile=authors (default): the arena the paper's authors trained on, from their public task code
# (eama.envs.profiles, docs/environment.md), and their MLP baseline: rl_games actor_critic with one
# shared [256, 128, 64] ELU trunk, linear action and value heads, state-independent log-std
# initialised to 0 (std 1). Only what differs from MlpOptions' defaults (eama/models/mlp.py) is set.
profile: authors             # arena profile passed to eama.envs.make_env
teams:                       # per-team settings
  ants:                      # the ants team
    mlp:                     # MLP baseline of this profile
      hidden: [256, 128, 64] # rl_games network.mlp.units
      shared_trunk: true     # separate: False
      std_init: 1.0          # sigma_init const 0 on the log-std
  bugs:                      # the bugs team
    mlp:                     # MLP baseline of this profile
      hidden: [256, 128, 64] # rl_games network.mlp.units
      shared_trunk: true     # separate: False
      std_init: 1.0          # sigma_init const 0 on the log-std
