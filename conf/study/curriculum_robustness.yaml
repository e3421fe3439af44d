# @package _global_
# Paper Section 5.2, Curriculum Robustness: the same two kinds of ants against curriculum-trained bugs (MLP teams).
#   python -m eama.train -m +study=curriculum_robustness scenario=3a2b experiment=laptop seed=0,1,2
study:                       # docs/studies.md
  name: curriculum_robustness  # folder <root>/curriculum_robustness/<scenario>/
  title: Curriculum robustness  # panel title
  opponent: curriculum MLP bugs  # what every condition faces
  conditions:                # matchup (conf/matchup/) -> label
    mlp-cur_vs_mlp-cur: curriculum ants          # shared with arch_ablation (run once)
    mlp-composite_vs_mlp-cur: non-curriculum ants   # condition: matchup -> label
hydra:                       # Hydra's own settings
  sweep:                     # multirun bookkeeping under the study root
    dir: ${study.root}/.hydra/${study.name}/${now:%Y%m%d-%H%M%S}  # job configs and launcher logs
  sweeper:                   # one job per matchup x the command line's seeds
    params:                  # keep equal to study.conditions
      +matchup: mlp-cur_vs_mlp-cur,mlp-composite_vs_mlp-cur   # the matchups swept
