# @package _global_
# stage=composite: both teams train on the composite reward for all epochs (off the curriculum).
# One team only: teams.<team>.stage=composite teams.<team>.curriculum=false
teams:
  ants:
    stage: composite                # ants reward
    curriculum: false        # ignore the curriculum's stages
  bugs:
    stage: composite                # bugs reward
    curriculum: false        # ignore the curriculum's stages
