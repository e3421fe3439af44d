# 3 Ants vs 2 Bugs (the paper's main setting; obs_dim 156)
name: null                   # optional "{m}a{n}b" label; null derives it from the counts (a mismatch fails)
num_ants: 3                  # ants team size
num_bugs: 2                  # bugs team size
