"""The arena as a BenchMARL task (optional: this module imports without benchmarl installed).

    from eama.envs.benchmarl_task import sumo_task
    task = sumo_task("2a1b", profile="authors", arena__episode_steps=200)   # a benchmarl TaskClass
    experiment = Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), ...)
    mask_benchmarl_losses(experiment)   # optional: losses over live agent-steps only (eama.envs.marl)

One group per team (`env.group_map`); the models see `(team, "observation")` only (the
`(team, "info")` extras and `(team, "mask")` are the task's info spec); the env carries
`EliminationMask` (eama.envs.marl) and BenchMARL's RewardSum; evaluation videos use
`env.render(mode="rgb_array")`.

Version caveat: BenchMARL 1.5.2 (the latest release) declares torchrl<0.12 and imports
`torchrl.collectors.SyncDataCollector`, which torchrl 0.15 renamed `Collector`. It is not a
dependency of eama (pip cannot install it next to torchrl 0.15 without --no-deps); to try it,
`pip install --no-deps benchmarl==1.5.2` (plus its small deps, e.g. hydra-core, av) and import it
through this module, which aliases the old name before benchmarl is imported (`torchrl_shim`).
"""
from __future__ import annotations

from typing import Any

MISSING = ("eama.envs.benchmarl_task needs the 'benchmarl' package (pip install --no-deps benchmarl==1.5.2; "
           "see docs/environment.md)")


def torchrl_shim() -> None:
    """Give torchrl >= 0.15 the collector name BenchMARL 1.5.2 imports (SyncDataCollector -> Collector)."""
    import torchrl.collectors as collectors

    if not hasattr(collectors, "SyncDataCollector"):
        collectors.SyncDataCollector = collectors.Collector


def _benchmarl():
    torchrl_shim()
    try:
        from benchmarl.environments.common import Task, TaskClass
    except ImportError as err:
        raise ImportError(MISSING) from err
    return Task, TaskClass


def _base(env):
    while hasattr(env, "base_env"):
        env = env.base_env
    return env


def _build():
    Task, TaskClass = _benchmarl()
    from torchrl.data import Composite

    from eama.envs import make_env
    from eama.envs.marl import EliminationMask

    class SumoTaskClass(TaskClass):
        """Config: scenario ("2a1b", ...), profile ("authors" | "paper"), and any make_env override
        (`arena__episode_steps`, `ants_reward`, ...)."""

        def get_env_fun(self, num_envs, continuous_actions, seed, device):
            config = dict(self.config)
            scenario = config.pop("scenario", "2a1b")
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
            spec = env.full_observation_spec_unbatched
            return Composite({g: Composite(observation=spec[g, "observation"].clone(), shape=spec[g].shape)
                              for g in self.group_map(env)})

        def info_spec(self, env):
            spec = env.full_observation_spec_unbatched.clone()
            return Composite({g: Composite({k: v for k, v in spec[g].items() if k != "observation"}, shape=spec[g].shape)
                              for g in self.group_map(env)})

        def state_spec(self, env):
            return None

        def action_spec(self, env):
            return env.full_action_spec_unbatched

        def action_mask_spec(self, env):
            return None

        def get_env_transforms(self, env):
            return [EliminationMask(self.group_map(env))]

        @staticmethod
        def env_name() -> str:
            return "eama"

    class SumoTask(Task):
        """The arena's scenarios as BenchMARL task names (configs given to get_task(config=...))."""

        SUMO = None

        @staticmethod
        def associated_class():
            return SumoTaskClass

    for cls in (SumoTaskClass, SumoTask):  # picklable (BenchMARL pickles the task): module attributes
        cls.__qualname__ = cls.__name__
    return SumoTaskClass, SumoTask


_CLASSES: dict[str, Any] = {}


def __getattr__(name: str):
    if name in ("SumoTaskClass", "SumoTask"):
        if not _CLASSES:
            _CLASSES.update(zip(("SumoTaskClass", "SumoTask"), _build()))
        return _CLASSES[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def sumo_task(scenario: str = "2a1b", **config):
    """A BenchMARL TaskClass of the arena: `scenario`, `profile=`, and make_env overrides."""
    return __getattr__("SumoTask").SUMO.get_task(config={"scenario": scenario, **config})


__all__ = ["sumo_task", "torchrl_shim", "MISSING"]  # SumoTaskClass, SumoTask: on first access (need benchmarl)
