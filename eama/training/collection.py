"""Data collection for training: the run's env constructor (picklable, for worker processes) and
the TorchRL collector over it."""
from __future__ import annotations

import functools
import os

from eama.schema.config import Config
from eama.storage.checkpoint import seed_rngs


def make_env_fn(cfg: Config, stages: dict[str, str], num_envs: int, seed: int):
    """A picklable env constructor (multi-process collectors call it in each worker)."""
    from eama.envs import make_env

    return functools.partial(make_env, cfg.scenario.label, num_envs=num_envs, seed=seed, device=cfg.device,
                             ants_reward=stages["ants"], bugs_reward=stages["bugs"], **arena_overrides(cfg))


def arena_overrides(cfg: Config) -> dict:
    """The run's arena as `make_env` keywords: its profile, revision and env section (what
    eama.storage.checkpoint.env_overrides reads back from a checkpoint)."""
    return {"profile": cfg.profile, "revision": cfg.arena_revision, **cfg.env_overrides()}


def _worker_env(seed: int, parent_pid: int, env_fn):
    """Build a collector worker's env after seeding the worker's own RNGs (torch, numpy, python).

    A spawned worker process starts from OS entropy, and its policy samples the actions: without
    this, `collector.num_workers > 1` runs differ from the first batch on. Called in the parent
    process (TorchRL may build an env there for its specs), it leaves the parent's RNGs alone."""
    if os.getpid() != parent_pid:
        from eama.utils.signals import ignore_stop_signals

        ignore_stop_signals()  # SIGTERM to the whole job: the run stops after its epoch and closes the workers
        seed_rngs(seed)
    return env_fn()


def make_collector(cfg: Config, policy, stages: dict[str, str], seed: int):
    """A TorchRL collector of `cfg.frames_per_batch` frames over the phase's env (one process, or
    `collector.num_workers` synchronised ones, each with its own seeds)."""
    from torchrl.collectors import Collector, MultiSyncCollector

    frames = cfg.frames_per_batch
    if cfg.collector.num_workers == 1:
        env = make_env_fn(cfg, stages, cfg.collector.num_envs, seed)()
        # a learner on a device: env, policy and the batch's storage there (the CPU path passes nothing, as before)
        devices = {} if cfg.device == "cpu" else {"device": cfg.device}
        return Collector(env, policy, frames_per_batch=frames, total_frames=-1, auto_register_policy_transforms=False,
                         **devices)
    w = cfg.collector.num_workers
    fns = [functools.partial(_worker_env, seed + 104729 * i, os.getpid(),
                             make_env_fn(cfg, stages, cfg.collector.num_envs // w, seed + 104729 * i))
           for i in range(w)]
    from torchrl.weight_update import SharedMemWeightSyncScheme

    # atomic: workers act with a private copy refreshed by update_policy_weights_() after each
    # update, never with half-updated weights.
    return MultiSyncCollector(fns, policy, frames_per_batch=frames, total_frames=-1,
                              auto_register_policy_transforms=False, cat_results="stack",
                              weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)})


__all__ = ["arena_overrides", "make_collector", "make_env_fn"]
