# @package _global_
# Section 5.2 in one sweep: curriculum ablation + robustness (4 matchups, MLP teams).
#   python -m eama.train -m +study=curriculum scenario=3a2b experiment=laptop seed=0,1,2
study:                       # docs/studies.md
  name: curriculum           # combined: fills the folders of its parts
  title: Paper Section 5.2   # title
  parts: [curriculum_ablation, curriculum_robustness]  # studies it fills
hydra:                       # Hydra's own settings
  sweep:                     # multirun bookkeeping under the study root
    dir: ${study.root}/.hydra/${study.name}/${now:%Y%m%d-%H%M%S}  # job configs and launcher logs
  sweeper:                   # one job per matchup x the command line's seeds
    params:                  # keep equal to the union of the parts' conditions
      +matchup: mlp-cur_vs_mlp-composite,mlp-composite_vs_mlp-composite,mlp-cur_vs_mlp-cur,mlp-composite_vs_mlp-cur   # the matchups swept
