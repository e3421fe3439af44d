# @package _global_
# reward=stage2: both teams train on the stage2 reward preset for all epochs (off the curriculum).
# One team only: teams.<team>.reward=stage2 teams.<team>.curriculum=false
teams:                       # per-team settings
  ants:                      # the ants team
    reward: stage2           # ants reward preset
    curriculum: false        # ignore the curriculum's phases
  bugs:                      # the bugs team
    reward: stage2           # bugs reward preset
    curriculum: false        # ignore the curriculum's phases
