# 2 Ants vs 1 Bug (paper Appendix; obs_dim = 5 + 27*2 + 35*1 = 94)
name: null                   # optional "{m}a{n}b" label; null derives it from the counts (a mismatch fails)
num_ants: 2                  # ants team size
num_bugs: 1                  # bugs team size
# The arena's own settings are the top-level env section (conf/config.yaml), e.g. +env.arena.episode_steps=200
