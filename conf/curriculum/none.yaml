# No curriculum: every team trains on its teams.<team>.reward preset for all train.epochs.
name: none                   # curriculum kind
stage1_fraction: 0.5         # unused without a curriculum
reset_optimizer: true        # unused without a curriculum
