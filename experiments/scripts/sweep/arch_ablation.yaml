# @package _global_
# Paper Section 5.3 (Architecture Ablation / Robustness): MAT vs MLP ants against MLP or MAT bugs, all on the curriculum.
# python -m eama.train -m --config-dir scripts +sweep=arch_ablation experiment=paper
hydra:                       # Hydra's own settings
  sweeper:                   # the basic sweeper
    params:                  # the grid (one job per combination)
      teams.ants.arch: mat,mlp                    # ants architecture
      teams.bugs.arch: mlp,mat                    # MLP bugs (ablation) or MAT bugs (robustness)
      scenario: 2a1b,3a1b,3a2b                    # the three settings
      seed: 0,1,2                                 # seeds
