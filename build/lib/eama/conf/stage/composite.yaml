# @package _global_
# stage=composite: both teams train on the composite reward for all epochs (off the curriculum).
# One team only: teams.<team>.stage=composite teams.<team>.curriculum=false
teams:                       # per-team settings
  ants:                      # the ants team
    stage: composite                # ants reward
    curriculum: false        # ignore the curriculum's stages
  bugs:                      # the bugs team
    stage: composite                # bugs reward
    curriculum: false        # ignore the curriculum's stages
