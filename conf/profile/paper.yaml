# @package _global_
# profile=paper: the arena as the paper's text describes it, with eama's hand-tuned bodies
# (eama.envs.profiles, docs/environment.md), and eama's own MLP baseline (separate actor and
# critic [128, 128], std 0.5: the defaults of MlpOptions, eama/models/mlp.py, so nothing to set).
profile: paper               # arena profile passed to eama.envs.make_env
