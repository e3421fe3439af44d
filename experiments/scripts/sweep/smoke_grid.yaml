# @package _global_
# Seconds-long grid over every scenario and arch (checks a sweep end to end).
# python -m eama.train -m --config-dir scripts +sweep=smoke_grid experiment=smoke
hydra:                       # Hydra's own settings
  sweeper:                   # the basic sweeper
    params:                  # the grid (one job per combination)
      scenario: 2a1b,3a1b,3a2b                    # the three settings
      arch: mat,mlp                               # both architectures
