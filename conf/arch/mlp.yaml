# @package _global_
# arch=mlp sets both teams; override one team afterwards with teams.<team>.arch=...
teams:
  ants:
    arch: mlp                 # ants architecture
  bugs:
    arch: mlp                 # bugs architecture
