"""The arena as a BenchMARL task (optional: this module imports without benchmarl installed).

    from eama.envs.benchmarl_task import sumo_task      # first: it readies torchrl for BenchMARL (below)
    from benchmarl.experiment import Experiment
    task = sumo_task("2a1b", profile="authors", arena__episode_steps=200)   # a benchmarl TaskClass
    experiment = Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), ...)
    mask_benchmarl_losses(experiment)   # losses over live agent-steps only (eama.envs.marl)

docs/outside-trainers.md is the guide (install, reward scale, config, limits);
experiments/examples/benchmarl_ppo.py runs it.

One group per team (`env.group_map`); the models see `(team, "observation")` only (the
`(team, "info")` extras and `(team, "mask")` are the task's info spec); the env carries
`EliminationMask` (eama.envs.marl) and BenchMARL's RewardSum; evaluation videos use
`env.render(mode="rgb_array")`. `reward_scale=` (task config, default 1) multiplies both teams'
rewards (a RewardScaling before the mask): BenchMARL's PPO normalises neither advantages nor values.

Versions: BenchMARL 1.5.2 (the latest release) declares torchrl<0.12 and imports
`torchrl.collectors.SyncDataCollector`, which torchrl 0.15 renamed `Collector`. It is not a
dependency of eama: install it with `pip install --no-deps -c constraints.txt benchmarl==1.5.2`
(a plain `pip install benchmarl` replaces torchrl with 0.11, where losses take no mask). Importing
this module aliases the old name (`torchrl_shim`), so BenchMARL imports after it; using the task
with a torchrl older than eama's raises, naming both versions.
"""
from __future__ import annotations

import math
from typing import Any

MISSING = ("eama.envs.benchmarl_task needs the 'benchmarl' package (pip install --no-deps -c constraints.txt "
           "benchmarl==1.5.2; see docs/outside-trainers.md)")
TORCHRL_MIN = (0, 15)  # Collector, LossModule.loss_mask_key: what eama and the mask need


def check_torchrl() -> None:
    """Raise if the installed torchrl is older than eama's (a plain `pip install benchmarl` downgrades it)."""
    import torchrl

    found = tuple(int(p) for p in torchrl.__version__.split("+")[0].split(".")[:2])
    if found < TORCHRL_MIN:
        raise ImportError(f"torchrl {torchrl.__version__} is installed; eama needs torchrl>={'.'.join(map(str, TORCHRL_MIN))} "
                          "(constraints.txt); a plain `pip install benchmarl` replaces it (and torch). Rebuild the venv "
                          "(`make clean install`), then add BenchMARL alone: `make benchmarl`")


def torchrl_shim() -> None:
    """Give torchrl >= 0.15 the collector name BenchMARL 1.5.2 imports (SyncDataCollector -> Collector)."""
    import torchrl.collectors as collectors

    if not hasattr(collectors, "SyncDataCollector"):
        collectors.SyncDataCollector = collectors.Collector


def _benchmarl():
    check_torchrl()
    try:
        from benchmarl.environments.common import Task, TaskClass
    except ImportError as err:
        raise ImportError(MISSING) from err
    return Task, TaskClass


def _base(env):
    while hasattr(env, "base_env"):
        env = env.base_env
    return env


def _transforms(config: dict, groups: dict) -> list:
    """The task's transforms: rewards x reward_scale (when not 1), then the elimination mask."""
    from torchrl.envs import RewardScaling

    from eama.envs.marl import EliminationMask

    scale = float(config.get("reward_scale", 1.0))
    if not math.isfinite(scale) or scale <= 0:
        raise ValueError(f"sumo_task: reward_scale must be a positive finite number, got {scale!r}")
    scaling = [] if scale == 1.0 else [RewardScaling(loc=0.0, scale=scale, in_keys=[(g, "reward") for g in groups])]
    return [*scaling, EliminationMask(groups)]


def _group_specs(env, groups, observation: bool):
    """Per group, its observation alone (observation=True) or every other per-agent entry (info)."""
    from torchrl.data import Composite

    spec = env.full_observation_spec_unbatched.clone()
    return Composite({g: Composite({k: v for k, v in spec[g].items() if (k == "observation") == observation},
                                   shape=spec[g].shape) for g in groups})


def _task_class(TaskClass):
    from eama.envs import make_env

    class SumoTaskClass(TaskClass):
        """Config: scenario ("2a1b", ...), profile ("authors" | "paper"), and any make_env override
        (`arena__episode_steps`, `ants_reward`, ...)."""

        def get_env_fun(self, num_envs, continuous_actions, seed, device):
            config = dict(self.config)
            scenario = config.pop("scenario", "2a1b")
            config.pop("reward_scale", None)  # the task's, not make_env's (get_env_transforms)
            return lambda: make_env(scenario, num_envs=num_envs, seed=seed, device=device, **config)

        def supports_continuous_actions(self) -> bool:
            return True

        def supports_discrete_actions(self) -> bool:
            return False

        def max_steps(self, env) -> int:
            return _base(env).cfg.arena.episode_steps

        def has_render(self, env) -> bool:
            return True

        def group_map(self, env) -> dict[str, list[str]]:
            return _base(env).group_map

        def observation_spec(self, env):
            return _group_specs(env, self.group_map(env), observation=True)

        def info_spec(self, env):
            return _group_specs(env, self.group_map(env), observation=False)

        def state_spec(self, env):
            return None

        def action_spec(self, env):
            return env.full_action_spec_unbatched

        def action_mask_spec(self, env):
            return None

        def get_env_transforms(self, env):
            return _transforms(self.config, self.group_map(env))

        @staticmethod
        def env_name() -> str:
            return "eama"

    return SumoTaskClass


def _build():
    Task, TaskClass = _benchmarl()
    SumoTaskClass = _task_class(TaskClass)

    class SumoTask(Task):
        """The arena's scenarios as BenchMARL task names (configs given to get_task(config=...))."""

        SUMO = None

        @staticmethod
        def associated_class():
            return SumoTaskClass

    for cls in (SumoTaskClass, SumoTask):  # picklable (BenchMARL pickles the task): module attributes
        cls.__qualname__ = cls.__name__
    return SumoTaskClass, SumoTask


torchrl_shim()  # at import, as promised above: `import benchmarl` may come next

_CLASSES: dict[str, Any] = {}


def __getattr__(name: str):
    if name in ("SumoTaskClass", "SumoTask"):
        if not _CLASSES:
            _CLASSES.update(zip(("SumoTaskClass", "SumoTask"), _build()))
        return _CLASSES[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def sumo_task(scenario: str = "2a1b", **config):
    """A BenchMARL TaskClass of the arena: `scenario`, `profile=`, `reward_scale=`, and make_env overrides."""
    check_torchrl()
    return __getattr__("SumoTask").SUMO.get_task(config={"scenario": scenario, **config})


__all__ = ["sumo_task", "torchrl_shim", "check_torchrl", "MISSING"]  # SumoTaskClass, SumoTask: on first access (need benchmarl)
