# @package _global_
# Paper Section 5.2, Curriculum Ablation (Figures 5/6 left, 12/13, 14/15): curriculum vs non-curriculum
# ants against non-curriculum bugs, MLP teams ("Both methods use simple multilayer perceptrons").
#   python -m eama.train -m +study=curriculum_ablation scenario=3a2b experiment=laptop seed=0,1,2
study:                       # docs/studies.md
  name: curriculum_ablation  # folder <root>/curriculum_ablation/<scenario>/
  title: Curriculum ablation # panel title
  opponent: non-curriculum MLP bugs  # what every condition faces
  conditions:                # matchup (conf/matchup/) -> label
    mlp-cur_vs_mlp-composite: curriculum ants   # condition: matchup -> label
    mlp-composite_vs_mlp-composite: non-curriculum ants   # condition: matchup -> label
hydra:                       # Hydra's own settings
  sweep:                     # multirun bookkeeping (job logs, submitit files) under the study root
    dir: ${study.root}/.hydra/${study.name}/${now:%Y%m%d-%H%M%S}  # job configs and launcher logs
  sweeper:                   # the basic sweeper: one job per matchup x the command line's seeds
    params:                  # keep equal to study.conditions (tests/test_study.py checks it)
      +matchup: mlp-cur_vs_mlp-composite,mlp-composite_vs_mlp-composite   # the matchups swept
