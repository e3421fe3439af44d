# @package _global_
# The laptop job over three seeds (the evidence in docs/training.md): ~1 hour on 2 cores, run sequentially.
# python -m eama.train -m --config-dir scripts +sweep=laptop_seeds
hydra:                       # Hydra's own settings
  sweeper:                   # the basic sweeper
    params:                  # the grid (one job per combination)
      seed: 0,1,2                                 # seeds
