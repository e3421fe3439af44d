# @package _global_
# arch=mlp sets both teams; override one team afterwards with teams.<team>.arch=...
teams:                       # per-team settings
  ants:                      # the ants team
    arch: mlp                 # ants architecture
  bugs:                      # the bugs team
    arch: mlp                 # bugs architecture
