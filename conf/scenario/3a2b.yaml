# 3 Ants vs 2 Bugs (the paper's main setting; obs_dim 156)
num_ants: 3                  # ants team size
num_bugs: 2                  # bugs team size
env: {}                      # extra keyword overrides for eama.envs.make_env
