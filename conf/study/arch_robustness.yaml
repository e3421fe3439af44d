# @package _global_
# Paper Section 5.3, Architecture Robustness: the same MAT and MLP ants against MAT bugs (all on the curriculum).
#   python -m eama.train -m +study=arch_robustness scenario=3a2b experiment=laptop seed=0,1,2
study:                       # docs/studies.md
  name: arch_robustness      # folder <root>/arch_robustness/<scenario>/
  title: Architecture robustness  # panel title
  opponent: curriculum MAT bugs  # what every condition faces
  conditions:                # matchup (conf/matchup/) -> label
    mat-cur_vs_mat-cur: MAT ants   # condition: matchup -> label
    mlp-cur_vs_mat-cur: MLP ants   # condition: matchup -> label
hydra:                       # Hydra's own settings
  sweep:                     # multirun bookkeeping under the study root
    dir: ${study.root}/.hydra/${study.name}/${now:%Y%m%d-%H%M%S}  # job configs and launcher logs
  sweeper:                   # one job per matchup x the command line's seeds
    params:                  # keep equal to study.conditions
      +matchup: mat-cur_vs_mat-cur,mlp-cur_vs_mat-cur   # the matchups swept
