"""eama: embodied, asymmetric multi-agent RL (Ants vs Bugs sumo in MuJoCo)."""
import os

# Process-wide defaults that must be in place before mujoco / torch are first imported
# (both are imported lazily through eama.*; a user's own setting always wins):
# - offscreen rendering: MuJoCo picks its GL backend at import (MUJOCO_GL=glfw for a viewer);
# - passive OpenMP waiting: the 2 simulation threads share the cores with torch, and torch's
#   default spin-wait made small ops 10-100x slower on a busy 2-core machine.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
