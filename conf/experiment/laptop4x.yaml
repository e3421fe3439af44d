# @package _global_
# The laptop job at 4x its frames (13.1 M a run, 10% of the paper's): the campaign's budget arm
# (experiments/laptop-r2-4x), e.g. python -m eama.train -m +study=arch_robustness experiment=laptop4x seed=0,1
defaults:                    # everything else as the laptop job
  - laptop
experiment: laptop4x         # preset name (run-folder prefix; studies/laptop4x by default)
train:                       # loop length
  epochs: 3200               # 1600 stage-1 + 1600 stage-2 epochs of 4096 frames (4x laptop's 800)
