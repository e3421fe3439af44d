# 2 Ants vs 1 Bug (paper Appendix; obs_dim = 5 + 27*2 + 35*1 = 94)
name: null                   # optional "{m}a{n}b" label; null derives it from the counts (a mismatch fails)
num_ants: 2                  # ants team size
num_bugs: 1                  # bugs team size
env: {}                      # extra keyword overrides for eama.envs.make_env (e.g. +scenario.env.arena__episode_steps=200)
