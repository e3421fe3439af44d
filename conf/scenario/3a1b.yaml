# 3 Ants vs 1 Bug (obs_dim 121)
name: null                   # optional "{m}a{n}b" label; null derives it from the counts (a mismatch fails)
num_ants: 3                  # ants team size
num_bugs: 1                  # bugs team size
