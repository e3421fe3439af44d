# @package _global_
# All four studies of the paper (Sections 5.2-5.3) in one sweep: 7 matchups, the shared one
# (mlp-cur_vs_mlp-cur) once; each run is linked into every study folder that uses it.
#   python -m eama.train -m +study=paper scenario=3a2b experiment=laptop seed=0,1,2
study:                       # docs/studies.md
  name: paper                # combined: fills the folders of its parts
  title: Paper Sections 5.2-5.3  # title
  parts: [curriculum_ablation, curriculum_robustness, arch_ablation, arch_robustness]  # studies it fills
hydra:                       # Hydra's own settings
  sweep:                     # multirun bookkeeping under the study root
    dir: ${study.root}/.hydra/${study.name}/${now:%Y%m%d-%H%M%S}  # job configs and launcher logs
  sweeper:                   # one job per matchup x the command line's seeds (the union of the parts' conditions)
    params:                  # keep equal to the union of the parts' conditions
      +matchup: mlp-cur_vs_mlp-composite,mlp-composite_vs_mlp-composite,mlp-cur_vs_mlp-cur,mlp-composite_vs_mlp-cur,mat-cur_vs_mlp-cur,mat-cur_vs_mat-cur,mlp-cur_vs_mat-cur   # the matchups swept
