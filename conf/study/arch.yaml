# @package _global_
# Section 5.3 in one sweep: architecture ablation + robustness (4 matchups, all on the curriculum).
#   python -m eama.train -m +study=arch scenario=3a2b experiment=laptop seed=0,1,2
study:                       # docs/studies.md
  name: arch                 # combined: fills the folders of its parts
  title: Paper Section 5.3   # title
  parts: [arch_ablation, arch_robustness]  # studies it fills
hydra:                       # Hydra's own settings
  sweep:                     # multirun bookkeeping under the study root
    dir: ${study.root}/.hydra/${study.name}/${now:%Y%m%d-%H%M%S}  # job configs and launcher logs
  sweeper:                   # one job per matchup x the command line's seeds
    params:                  # keep equal to the union of the parts' conditions
      +matchup: mat-cur_vs_mlp-cur,mlp-cur_vs_mlp-cur,mat-cur_vs_mat-cur,mlp-cur_vs_mat-cur   # the matchups swept
