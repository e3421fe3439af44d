# @package _global_
# stage=stage1: both teams train on the stage1 reward for all epochs (off the curriculum).
# One team only: teams.<team>.stage=stage1 teams.<team>.curriculum=false
teams:                       # per-team settings
  ants:                      # the ants team
    stage: stage1                # ants reward
    curriculum: false        # ignore the curriculum's stages
  bugs:                      # the bugs team
    stage: stage1                # bugs reward
    curriculum: false        # ignore the curriculum's stages
