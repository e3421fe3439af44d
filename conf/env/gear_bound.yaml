# env=gear_bound: the authors' arena with each PD servo's force bounded by its MJCF gear (15), where the
# profile leaves it unbounded as the public task runs (docs/environment.md, the servo row).
ant:                         # AgentConfig of the ants
  max_torque: 15.0           # per-joint force bound (profile authors: inf)
bug:                         # AgentConfig of the bugs
  max_torque: 15.0           # per-joint force bound (profile authors: inf)
