# @package _global_
# reward=stage1: both teams train on the stage1 reward preset for all epochs (off the curriculum).
# One team only: teams.<team>.reward=stage1 teams.<team>.curriculum=false
teams:                       # per-team settings
  ants:                      # the ants team
    reward: stage1           # ants reward preset
    curriculum: false        # ignore the curriculum's phases
  bugs:                      # the bugs team
    reward: stage1           # bugs reward preset
    curriculum: false        # ignore the curriculum's phases
