# @package _global_
# Paper Section 5.2 (Curriculum Ablation / Robustness): curriculum vs non-curriculum (composite) MLP teams.
# python -m eama.train -m --config-dir scripts +sweep=curriculum_ablation experiment=paper
# Each job is one run folder under runs/; compare with experiments/scripts/plot_curves.py --group teams.ants.curriculum.
teams:                       # per-team settings
  ants:                      # the ants team
    reward: composite        # the reward preset of non-curriculum ants
  bugs:                      # the bugs team
    reward: composite        # the reward preset of non-curriculum bugs
hydra:                       # Hydra's own settings
  sweeper:                   # the basic sweeper
    params:                  # the grid (one job per combination)
      arch: mlp                                   # Section 5.2 uses MLPs for both teams
      teams.ants.curriculum: true,false           # curriculum vs composite ants
      teams.bugs.curriculum: true,false           # facing non-curriculum (ablation) or curriculum (robustness) bugs
      scenario: 2a1b,3a1b,3a2b                    # the three settings
      seed: 0,1,2                                 # seeds
