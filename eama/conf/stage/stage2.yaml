# @package _global_
# stage=stage2: both teams train on the stage2 reward for all epochs (off the curriculum).
# One team only: teams.<team>.stage=stage2 teams.<team>.curriculum=false
teams:                       # per-team settings
  ants:                      # the ants team
    stage: stage2                # ants reward
    curriculum: false        # ignore the curriculum's stages
  bugs:                      # the bugs team
    stage: stage2                # bugs reward
    curriculum: false        # ignore the curriculum's stages
