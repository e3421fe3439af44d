# @package _global_
# Paper Section 5.3, Architecture Ablation: MAT vs MLP ants (curriculum) against MLP bugs (curriculum).
#   python -m eama.train -m +study=arch_ablation scenario=3a2b experiment=laptop seed=0,1,2
study:                       # docs/studies.md
  name: arch_ablation        # folder <root>/arch_ablation/<scenario>/
  title: Architecture ablation  # panel title
  opponent: curriculum MLP bugs  # what every condition faces
  conditions:                # matchup (conf/matchup/) -> label
    mat-cur_vs_mlp-cur: MAT ants   # condition: matchup -> label
    mlp-cur_vs_mlp-cur: MLP ants                 # shared with curriculum_robustness (run once)
hydra:                       # Hydra's own settings
  sweep:                     # multirun bookkeeping under the study root
    dir: ${study.root}/.hydra/${study.name}/${now:%Y%m%d-%H%M%S}  # job configs and launcher logs
  sweeper:                   # one job per matchup x the command line's seeds
    params:                  # keep equal to study.conditions
      +matchup: mat-cur_vs_mlp-cur,mlp-cur_vs_mlp-cur   # the matchups swept
