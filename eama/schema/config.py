"""Typed configuration behind every Hydra group in conf/.

Hydra composes the YAML; `to_config` merges it onto these dataclasses (OmegaConf structured
config: an unknown key or a wrongly typed value raises) and `Config.validate()` checks the
values (unknown scenario/arch/stage, num_envs < 1, minibatch larger than the batch, ...)
before any work starts. The sections (ScenarioConfig, AlgoConfig, ...) and their own checks are
in eama.schema.sections; this module holds the whole (Config), the checks that span sections,
and the way in from Hydra and from stored dicts. docs/training.md explains each choice.
"""
from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass, field
from typing import Any, Dict, List, Optional

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from eama.envs.config import EnvConfig
from eama.envs.profiles import PROFILES
from eama.envs.settings import TEAMS
from eama.models.registry import model_spec, registered_models
from eama.schema.compat import flat_env_overrides, upgrade_config_dict
from eama.schema.defaults import default, defaults_of
from eama.schema.sections import (
    AlgoConfig,
    CollectorConfig,
    ConfigError,
    CurriculumConfig,
    EvalConfig,
    LoggerConfig,
    ScenarioConfig,
    StudyConfig,
    TeamConfig,
    TeamsConfig,
    TrainConfig,
)
from eama.utils.cli import device_problem, device_syntax_problem
from eama.utils.plugins import PluginError, load_plugins, require_imported


@dataclass
class Config:
    experiment: str = default('experiment')
    seed: int = default('seed')
    profile: str = default('profile')  # arena profile (eama.envs.profiles): authors | paper
    arena_revision: Optional[int] = default('arena_revision')  # None: the profile's latest, recorded as a number
    device: str = default('device')
    run_dir: Optional[str] = default('run_dir')
    runs_root: str = default('runs_root')
    resume: Optional[str] = default('resume')
    plugins: List[str] = field(default_factory=defaults_of('plugins'))  # modules imported before the rest is read (eama/utils/plugins.py)
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    teams: TeamsConfig = field(default_factory=TeamsConfig)
    algo: AlgoConfig = field(default_factory=AlgoConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    study: StudyConfig = field(default_factory=StudyConfig)
    # The arena's settings that differ from its profile: {section: {field: value}}, sections and
    # fields those of eama.envs.config.EnvConfig (env.arena.episode_steps=16, env.physics.substeps=2,
    # env.ants_reward.scales.center=0.5); given to make_env as arena__episode_steps=16, ...
    env: Dict[str, Any] = field(default_factory=defaults_of('env'))

    def __post_init__(self) -> None:
        if self.study.root is None:  # the YAML's studies/${experiment}, for a Config built in Python
            self.study.root = f"studies/{self.experiment}"
        if self.arena_revision is None and self.profile in PROFILES:  # a run records the arena it ran in
            self.arena_revision = PROFILES[self.profile].revision

    # -- derived --------------------------------------------------------------------------
    @property
    def frames_per_batch(self) -> int:
        return self.collector.num_envs * self.algo.horizon

    def team(self, name: str) -> TeamConfig:
        return getattr(self.teams, name)

    def phases(self) -> list[dict]:
        """[{name, epochs, stages: {team: reward preset}}] in order: the curriculum's phases (named
        after the paper's curriculum stages); a team off the curriculum keeps its `reward`."""
        c, e = self.curriculum, self.train.epochs
        if c.name == "none" or not any(self.team(t).curriculum for t in TEAMS):  # nobody changes reward
            return [{"name": "main", "epochs": e, "stages": {t: self.team(t).reward for t in TEAMS}}]
        n1 = max(1, int(round(e * c.stage1_fraction)))
        out = []
        for name, epochs in (("stage1", n1), ("stage2", e - n1)):
            if epochs > 0:
                stages = {t: (name if self.team(t).curriculum else self.team(t).reward) for t in TEAMS}
                out.append({"name": name, "epochs": epochs, "stages": stages})
        return out

    def env_overrides(self) -> dict:
        """`env` as make_env keywords ({"arena__episode_steps": 16, ...}); the profile is not among them."""
        return flat_env_overrides(self.env)

    def to_dict(self) -> dict:
        d = asdict(self)
        for t in d["teams"].values():  # teams.<team>.<arch>: the options blocks, flat as in the YAML
            t.update(t.pop("options"))
        return d

    def _env_errors(self) -> list[str]:
        """`env` checked against EnvConfig: unknown sections or fields, and bad values (by building it)."""
        if not isinstance(self.env, dict):
            return [f"env must be a mapping of sections {list(ENV_SECTIONS)}, got {self.env!r}"]
        bad = [k for k in self.env if k not in ENV_SECTIONS]
        if bad:
            return [f"env.{bad[0]} unknown; expected one of {list(ENV_SECTIONS)}"]
        for section, fields in self.env.items():
            if not isinstance(fields, dict):
                return [f"env.{section} must be a mapping of its fields, got {fields!r}"]
        if self.profile not in PROFILES or self.scenario.num_ants < 1 or self.scenario.num_bugs < 1:
            return []  # reported on their own
        revision = self.arena_revision
        if revision is not None and revision not in [r.number for r in PROFILES[self.profile].revisions]:
            return []  # reported on its own
        flat = {k.replace("__", "."): v for k, v in self.env_overrides().items()}
        try:
            EnvConfig.from_overrides(self.scenario.label, profile=self.profile, revision=revision, **flat)
        except (ValueError, TypeError) as err:
            return [f"env: {err}".replace("unknown env override '", "unknown key 'env.")]
        return []

    def _device_errors(self) -> list[str]:
        """device: cpu, or a CUDA device torch sees (policies, PPO and batches there); the warp backend's extra."""
        import importlib.util

        errs = []
        physics = self.env.get("physics") if isinstance(self.env, dict) else None  # a non-mapping: _env_errors says so
        if isinstance(physics, dict) and physics.get("backend") == "warp" and importlib.util.find_spec("mujoco_warp") is None:
            errs.append("env.physics.backend=warp needs the gpu extra (pip install -c constraints.txt -e '.[gpu]')")
        if self.device == "cpu":
            return errs
        problem = device_problem(self.device)
        if problem:
            errs.append(problem)
        if self.collector.num_workers > 1:
            errs.append(f"device={self.device!r} collects in one process (collector.num_workers=1), got "
                        f"collector.num_workers={self.collector.num_workers}")
        return errs

    def validate(self, machine: bool = True) -> "Config":
        """Every problem of every section, in one ConfigError line; the config itself when there is none.
        `machine=False` leaves out what only this machine decides (the device torch sees, the warp extra):
        a stored run trained on a GPU is read back on a CPU-only machine (reports, cross-play, sweeps)."""
        errs = [*self.scenario.errors(), *self._run_errors(machine)]
        for t in TEAMS:
            errs += self.team(t).errors(f"teams.{t}")
        errs += self._env_errors()
        errs += self.curriculum.errors() + self.collector.errors()
        errs += self.algo.errors(self.collector.num_envs, {f"teams.{t}.lr": self.team(t).lr for t in TEAMS})
        errs += self.train.errors()
        if self.train.checkpoint_every < 0 or self.eval.every < 0:
            errs.append(f"train.checkpoint_every and eval.every must be >= 0 (0: off), got "
                        f"{self.train.checkpoint_every}, {self.eval.every}")
        errs += self.eval.errors() + self.logger.errors()
        if errs:  # one line, every problem named
            raise ConfigError("invalid configuration: " + "; ".join(errs))
        return self

    def _run_errors(self, machine: bool = True) -> list[str]:
        """The run's own fields: seed, arena profile and revision, device (with `machine`)."""
        errs = []
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2 ** 32:
            errs.append(f"seed={self.seed!r}: expected an integer in [0, 2**32 - 1] (numpy's seed range)")
        if self.profile not in PROFILES:
            errs.append(f"profile={self.profile!r} unknown; expected one of {list(PROFILES)}")
        elif self.arena_revision is not None:
            try:
                PROFILES[self.profile].check_revision(self.arena_revision)
            except ValueError as err:
                errs.append(f"arena_revision={self.arena_revision!r}: {err}")
        if machine:
            errs += self._device_errors()
        elif (problem := device_syntax_problem(self.device)) is not None:
            errs.append(problem)
        return errs


def _model_options(arch: str, block: Any, where: str) -> Any:
    """The options dataclass of `arch` with `block` merged onto its defaults (unknown keys, bad types: ConfigError)."""
    try:
        merged = OmegaConf.merge(OmegaConf.structured(model_spec(arch).options), block or {})
        return OmegaConf.to_object(merged)
    except OmegaConfBaseException as err:  # one line: OmegaConf's message, then the key it is about
        msg = str(getattr(err, "msg", None) or err).strip().splitlines()[0]
        key = getattr(err, "full_key", None)
        raise ConfigError(f"invalid configuration: {where}: {msg}" + (f" (key {where}.{key})" if key else "")) from None


ENV_SECTIONS = tuple(f.name for f in dataclasses.fields(EnvConfig)
                     if f.name not in ("num_ants", "num_bugs", "profile", "revision"))


def to_config(cfg: DictConfig | dict, machine: bool = True) -> Config:
    """Merge a composed Hydra config onto `Config`; unknown keys / bad types raise ConfigError.

    Each team's options blocks (teams.<team>.<arch>, one per registered arch) are merged onto the
    arch's options dataclass; a block that is absent gets that dataclass's defaults."""
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    cfg = upgrade_config_dict({k: v for k, v in dict(cfg).items() if k != "hydra"})
    cfg.setdefault("arena_revision", None)  # not given: the profile's latest (Config.__post_init__), not the schema's
    try:  # first: what they register (archs, learners, reward terms) is read below
        load_plugins(cfg.get("plugins", []))
    except PluginError as err:
        raise ConfigError(f"invalid configuration: {err}") from None
    archs = registered_models()
    blocks: dict[str, dict] = {}
    teams = cfg.get("teams")
    if isinstance(teams, dict):
        teams = {t: dict(tc) if isinstance(tc, dict) else tc for t, tc in teams.items()}
        for t, tc in teams.items():
            if isinstance(tc, dict):
                blocks[t] = {a: tc.pop(a) for a in archs if a in tc}
        cfg = {**cfg, "teams": teams}
    schema = OmegaConf.structured(Config)
    try:
        merged = OmegaConf.merge(schema, cfg)
        obj: Config = OmegaConf.to_object(merged)  # type: ignore[assignment]
    except OmegaConfBaseException as err:  # one line: OmegaConf's message, then the key it is about
        msg = str(getattr(err, "msg", None) or err).strip().splitlines()[0]
        key = getattr(err, "full_key", None)
        raise ConfigError(f"invalid configuration: {msg}" + (f" (key {key})" if key else "")) from None
    for t in TEAMS:
        given = blocks.get(t, {})
        obj.team(t).options = {a: _model_options(a, given.get(a), f"teams.{t}.{a}") for a in archs}
    return obj.validate(machine)


def hydra_model_defaults() -> dict:
    """The Hydra node `team_models` (first in conf/config.yaml's defaults): every team gets
    every registered arch's options block, its defaults from the options dataclass (their one source)."""
    opts = {arch: asdict(model_spec(arch).default_options()) for arch in registered_models()}
    return {"teams": {t: {a: dict(v) for a, v in opts.items()} for t in TEAMS}}


def store_hydra_model_defaults() -> None:
    """(Re)store the `team_models` node in Hydra's ConfigStore (before composing: picks up archs registered since)."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="team_models", node=hydra_model_defaults())


def from_dict(d: dict, source: str = "a stored configuration") -> Config:
    """Rebuild a Config from `Config.to_dict()` (checkpoints and config.json store the plain dict),
    including dicts written by older versions (`upgrade_config_dict`). The plugins it names must be
    imported already (a stored file never imports code; eama.utils.plugins.require_imported)."""
    try:
        require_imported(d.get("plugins", []) if isinstance(d, dict) else [], source)
    except PluginError as err:
        raise ConfigError(str(err)) from None
    return to_config(upgrade_config_dict(d, stored=True), machine=False)  # a run made elsewhere reads back here
