# @package _global_
# arch=mat sets both teams; override one team afterwards with teams.<team>.arch=...
teams:                       # per-team settings
  ants:                      # the ants team
    arch: mat                 # ants architecture
  bugs:                      # the bugs team
    arch: mat                 # bugs architecture
