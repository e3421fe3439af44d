"""eama: embodied, asymmetric multi-agent RL (Ants vs Bugs sumo in MuJoCo)."""
import os

# Offscreen rendering by default: MuJoCo picks its GL backend when first imported, so this must
# come before any `import mujoco`. Set MUJOCO_GL=glfw yourself for an on-screen viewer.
os.environ.setdefault("MUJOCO_GL", "egl")
