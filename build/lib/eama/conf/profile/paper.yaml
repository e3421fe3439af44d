# @package _global_
# profile=paper: the arena as the paper's text describes it, with eama's hand-tuned bodies
# (eama.envs.profiles, docs/environment.md), and eama's own MLP baseline (separate actor and
# critic [128, 128], std 0.5).
profile: paper               # arena profile passed to eama.envs.make_env
teams:                       # per-team settings
  ants:                      # the ants team
    mlp:                     # MLP baseline of this profile
      hidden: [128, 128]     # hidden widths of actor and critic
      shared_trunk: false    # separate actor and critic
      std_init: 0.5          # initial action std
      activation: elu        # activation
  bugs:                      # the bugs team
    mlp:                     # MLP baseline of this profile
      hidden: [128, 128]     # hidden widths of actor and critic
      shared_trunk: false    # separate actor and critic
      std_init: 0.5          # initial action std
      activation: elu        # activation
