"""Training algorithms: per-team PPO (`eama.algo.ppo`)."""
from eama.algo.ppo import TeamPPO, ppo_step

__all__ = ["TeamPPO", "ppo_step"]
