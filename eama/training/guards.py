"""Checks that stop a training run before it produces garbage: physics diverging in most worlds of
a batch, non-finite weights after an update. Each raises TrainingError with one line saying what
happened and what to change; the run folder keeps its last good checkpoint and metrics. And one
that stops it before it starts: a batch that cannot fit in this machine's memory (ConfigError)."""
from __future__ import annotations

import os

from eama.schema.config import Config, ConfigError
from eama.storage.checkpoint import nonfinite_weights

# Bytes a collected batch holds per observation float (float32): the observation, the next one,
# and about as much again in actions, log-probabilities, values, rewards, masks and the
# advantages computed over it; a lower bound (the update's activations come on top).
BATCH_BYTES_PER_OBS_FLOAT = 4 * 3


def machine_memory_bytes() -> int | None:
    """Physical memory of this machine (None where the OS does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def check_batch_memory(cfg: Config, memory: int | None = None) -> None:
    """ConfigError before anything is built when one collected batch (collector.num_envs x
    algo.horizon env-steps of every agent's observation) would need more than 80% of this machine's
    memory: such a run would swap or be killed for memory before its first epoch ends."""
    from eama.envs import observation_size

    memory = machine_memory_bytes() if memory is None else memory
    if not memory or not cfg.collector.check_memory:
        return
    m, n = cfg.scenario.num_ants, cfg.scenario.num_bugs
    need = cfg.collector.num_envs * cfg.algo.horizon * (m + n) * observation_size(m, n) * BATCH_BYTES_PER_OBS_FLOAT
    if need > 0.8 * memory:
        raise ConfigError(f"collector.num_envs={cfg.collector.num_envs} x algo.horizon={cfg.algo.horizon} at "
                          f"{cfg.scenario.label}: one batch needs at least {need / 2**30:.1f} GiB, and this machine has "
                          f"{memory / 2**30:.1f} GiB; lower collector.num_envs or algo.horizon (or collector.check_memory=false "
                          "if you know better)")


class TrainingError(RuntimeError):
    """Training stopped because going on would only produce garbage (non-finite weights, physics
    diverging in most worlds). The run folder keeps its last good checkpoint and metrics."""


def check_physics(resets: float, world_steps: int, cfg: Config, epoch: int) -> None:
    """TrainingError when most world-steps of a batch end in a physics reset: such a batch is
    length-1 non-episodes, and training on it would only hide the broken physics settings."""
    limit = cfg.train.max_physics_reset_fraction
    if resets > limit * world_steps:
        raise TrainingError(
            f"epoch {epoch}: physics diverged in {resets:.0f} of {world_steps} world-steps "
            f"({resets / world_steps:.0%}), more than train.max_physics_reset_fraction={limit:g}; check the "
            f"arena's physics settings (env: {cfg.env or 'defaults'}); nothing of "
            "this epoch is trained on or saved")


def check_finite_weights(policies: dict, trainers: dict, epoch: int, saved_epoch: int | None) -> None:
    """TrainingError if an update left NaN/inf in a model (the next collection would feed NaN
    actions to the env, and no checkpoint may hold them)."""
    for t, pol in policies.items():
        bad = nonfinite_weights({"teams": {t: {"model_state": pol.model.state_dict()}}})
        if bad:
            saved = "none written yet" if saved_epoch is None else f"epoch {saved_epoch}"
            raise TrainingError(
                f"epoch {epoch}: the {t} team's weights hold NaN/inf after the update "
                f"({', '.join(b.split('/', 1)[1] for b in bad[:3])}) at lr {trainers[t].lr:g}; nothing of "
                f"this epoch is saved (last checkpoint: {saved}); lower teams.{t}.lr / algo.lr and start "
                "again (init_from= the last checkpoint keeps its weights)")


__all__ = ["TrainingError", "check_finite_weights", "check_physics"]
