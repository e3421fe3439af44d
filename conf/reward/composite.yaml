# @package _global_
# reward=composite: both teams train on the composite reward preset for all epochs (off the curriculum).
# One team only: teams.<team>.reward=composite teams.<team>.curriculum=false
teams:                       # per-team settings
  ants:                      # the ants team
    reward: composite        # ants reward preset
    curriculum: false        # ignore the curriculum's phases
  bugs:                      # the bugs team
    reward: composite        # bugs reward preset
    curriculum: false        # ignore the curriculum's phases
