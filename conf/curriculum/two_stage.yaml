# Paper Section 4.1: stage 1 (centering reward) then stage 2 (chase reward), initialised from stage 1.
name: two_stage              # curriculum kind
stage1_fraction: 0.5         # share of train.epochs spent in stage 1 (paper: 1000 of 2000)
reset_optimizer: true        # fresh Adam state, learning rate and value normaliser at the stage switch for the teams whose reward changes (as a new run from a checkpoint)
