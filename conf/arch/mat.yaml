# @package _global_
# arch=mat sets both teams; override one team afterwards with teams.<team>.arch=...
teams:
  ants:
    arch: mat                 # ants architecture
  bugs:
    arch: mat                 # bugs architecture
