"""Training algorithms: the team-learner registry (`eama.algo.registry`, its contract written there)
and per-team PPO (`eama.algo.ppo`, registered as "ppo").

Nothing is imported here, so eama.schema reads the registry without importing a learner.
"""
