"""Typed configuration behind every Hydra group in conf/.

Hydra composes the YAML; `to_config` merges it onto these dataclasses (OmegaConf structured
config: an unknown key or a wrongly typed value raises) and `Config.validate()` checks the
values (unknown scenario/arch/stage, num_envs < 1, minibatch larger than the batch, ...)
before any work starts. docs/training.md explains each choice.
"""
from __future__ import annotations

import dataclasses
import importlib.resources
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from eama.algo.registry import registered_learners
from eama.envs.config import EnvConfig, parse_scenario
from eama.envs.profiles import PROFILES
from eama.envs.settings import REWARD_PRESETS, TEAMS
from eama.models.registry import UnknownModelError, model_spec, registered_models
from eama.schema.compat import flat_env_overrides, upgrade_config_dict
from eama.utils.plugins import PluginError, load_plugins

# The top-level conf/ folder, shipped as the package eama.conf (the one source of defaults)
CONF_DIR = Path(str(importlib.resources.files("eama.conf")))

REWARDS = tuple(REWARD_PRESETS)  # stage1, stage2, composite: the reward presets a team trains on
CURRICULA = ("none", "two_stage")
MAX_LR = 1.0  # the largest learning rate accepted (Table 1: 3e-4; the adaptive rule stays within lr_max)


class ConfigError(ValueError):
    """A configuration value is invalid (raised before any work starts)."""


@dataclass
class ScenarioConfig:
    name: Optional[str] = None  # "{m}a{n}b"; derived from the counts when None
    num_ants: int = 2
    num_bugs: int = 1

    @property
    def label(self) -> str:
        return f"{self.num_ants}a{self.num_bugs}b"


def default_model_options() -> Dict[str, Any]:
    """{arch: options dataclass with its defaults} for every registered arch (eama.models.registry)."""
    return {arch: model_spec(arch).default_options() for arch in registered_models()}


@dataclass
class TeamConfig:
    """One team's settings. Each registered arch has an options block, teams.<team>.<arch>.<option>
    (read as `tc.mat`, `tc.mlp`, ...; stored in `options`, written flat by Config.to_dict)."""

    arch: str = "mat"
    reward: str = "composite"  # reward preset when this team does not follow the curriculum
    curriculum: bool = True  # follow the curriculum's phases (stage1 -> stage2)
    frozen: bool = False  # no updates (observation statistics frozen too)
    init_from: Optional[str] = None  # checkpoint path; this team's weights are loaded from it
    lr: Optional[float] = None  # per-team learning rate (None: algo.lr)
    options: Dict[str, Any] = field(default_factory=default_model_options)  # arch -> its options dataclass

    def __getattr__(self, name: str):  # tc.<arch>: that arch's options block
        opts = self.__dict__.get("options")
        if not name.startswith("__") and opts is not None and name in opts:
            return opts[name]
        raise AttributeError(f"{type(self).__name__!s} has no attribute {name!r}")

    def model_kwargs(self) -> dict:
        """The options of this team's architecture (ConfigError naming the registered archs if unknown)."""
        try:
            spec = model_spec(self.arch)
        except UnknownModelError:
            raise ConfigError(f"teams.*.arch={self.arch!r} has no options block: no model is registered under that "
                              f"name; expected one of {list(registered_models())}") from None
        return dict(asdict(self.options.get(self.arch) or spec.default_options()))


@dataclass
class TeamsConfig:
    ants: TeamConfig = field(default_factory=TeamConfig)
    bugs: TeamConfig = field(default_factory=TeamConfig)


@dataclass
class AlgoConfig:
    name: str = "ppo"
    lr: float = 3e-4
    gamma: float = 0.99
    lmbda: float = 0.95
    clip_epsilon: float = 0.2
    entropy_coeff: float = 0.0
    critic_coeff: float = 2.0
    max_grad_norm: float = 1.0
    horizon: int = 64
    mini_epochs: int = 4
    minibatch_size: int = 1024
    kl_threshold: float = 0.008
    lr_schedule: str = "adaptive"
    lr_min: float = 1e-6
    lr_max: float = 1e-2
    normalize_advantage: bool = True
    value_norm: bool = True
    clip_value: bool = True
    loss_critic_type: str = "l2"
    reward_scale: float = 1.0  # rewards x this before GAE (rl_games reward_shaper.scale_value; the authors' 0.01)


@dataclass
class CollectorConfig:
    num_envs: int = 64
    num_workers: int = 1
    check_memory: bool = True  # refuse a batch that cannot fit in this machine's memory (eama.training.guards)


@dataclass
class CurriculumConfig:
    name: str = "two_stage"
    stage1_fraction: float = 0.5
    reset_optimizer: bool = True


@dataclass
class TrainConfig:
    epochs: int = 800
    checkpoint_every: int = 25
    torch_threads: int = 1
    update_threads: int = 2
    max_physics_reset_fraction: float = 0.5  # stop when more of an epoch's world-steps diverge than this


@dataclass
class EvalConfig:
    episodes: int = 16
    num_envs: int = 16
    every: int = 0
    video: bool = True
    formation: bool = True  # formation metrics (eama.evaluation.formation) of the evaluation episodes, logged as eval/formation/*


@dataclass
class LoggerConfig:
    csv: bool = True
    wandb: bool = True
    wandb_mode: str = "offline"
    project: str = "eama"
    progress_bar: bool = True
    print_every: int = 0


@dataclass
class StudyConfig:
    """Set by `+study=<name>` (conf/study/, eama/studies/sweep.py): where a study's runs live and which
    team configurations (matchups, `+matchup=<name>`) belong to it. name=None: an ordinary run."""

    name: Optional[str] = None
    root: Optional[str] = None  # None: studies/<experiment> (conf/config.yaml: studies/${experiment}; Config.__post_init__)
    title: str = ""
    opponent: str = ""  # the bugs every condition of the study faces, in words
    conditions: Dict[str, str] = field(default_factory=dict)  # matchup name -> label in figures and tables
    parts: List[str] = field(default_factory=list)  # a combined study: the studies whose folders it fills


@dataclass
class Config:
    experiment: str = "laptop"
    seed: int = 0
    profile: str = "authors"  # arena profile (eama.envs.profiles): authors | paper
    arena_revision: Optional[int] = None  # the profile's revision (None: its latest, recorded as a number when the run starts)
    device: str = "cpu"
    run_dir: Optional[str] = None
    runs_root: str = "runs"
    resume: Optional[str] = None
    plugins: List[str] = field(default_factory=list)  # modules imported before the rest is read (eama/utils/plugins.py)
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
    env: Dict[str, Any] = field(default_factory=dict)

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
        import re

        import torch

        errs = []
        if isinstance(self.env, dict) and (self.env.get("physics") or {}).get("backend") == "warp" \
                and importlib.util.find_spec("mujoco_warp") is None:
            errs.append("env.physics.backend=warp needs the gpu extra (pip install -c constraints.txt -e '.[gpu]')")
        if self.device == "cpu":
            return errs
        if not re.fullmatch(r"cuda(:\d+)?", str(self.device)):
            return errs + [f"device={self.device!r} unknown; expected cpu, cuda or cuda:N"]
        index = int(self.device.split(":")[1]) if ":" in self.device else 0
        if not torch.cuda.is_available() or index >= torch.cuda.device_count():
            errs.append(f"device={self.device!r}: torch {torch.__version__} sees {torch.cuda.device_count()} CUDA "
                        "device(s); use device=cpu or a device it sees")
        if self.collector.num_workers > 1:
            errs.append(f"device={self.device!r} collects in one process (collector.num_workers=1), got "
                        f"collector.num_workers={self.collector.num_workers}")
        return errs

    def validate(self) -> "Config":
        errs: list[str] = []
        s = self.scenario
        if s.num_ants < 1 or s.num_bugs < 1:
            errs.append(f"scenario needs >= 1 ant and >= 1 bug, got num_ants={s.num_ants}, num_bugs={s.num_bugs}")
        if s.name is not None:
            try:
                counts = parse_scenario(s.name)
            except ValueError as err:
                errs.append(str(err))
            else:
                if counts != (s.num_ants, s.num_bugs):
                    errs.append(f"scenario.name={s.name!r} disagrees with num_ants={s.num_ants}, num_bugs={s.num_bugs}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2 ** 32:
            errs.append(f"seed={self.seed!r}: expected an integer in [0, 2**32 - 1] (numpy's seed range)")
        if self.profile not in PROFILES:
            errs.append(f"profile={self.profile!r} unknown; expected one of {list(PROFILES)}")
        elif self.arena_revision is not None:
            try:
                PROFILES[self.profile].check_revision(self.arena_revision)
            except ValueError as err:
                errs.append(f"arena_revision={self.arena_revision!r}: {err}")
        for t in TEAMS:
            tc = self.team(t)
            if tc.arch not in registered_models():
                errs.append(f"teams.{t}.arch={tc.arch!r} unknown; expected one of {list(registered_models())}")
            if tc.reward not in REWARDS:
                errs.append(f"teams.{t}.reward={tc.reward!r} unknown; expected one of {list(REWARDS)}")
            if tc.lr is not None and not 0 < tc.lr <= MAX_LR:  # also catches NaN and inf
                errs.append(f"teams.{t}.lr must be a finite number in (0, {MAX_LR:g}], got {tc.lr}")
            for arch, opts in tc.options.items():
                if hasattr(opts, "validate"):
                    errs.extend(opts.validate(f"teams.{t}.{arch}"))
        errs.extend(self._env_errors())
        if self.curriculum.name not in CURRICULA:
            errs.append(f"curriculum={self.curriculum.name!r} unknown; expected one of {list(CURRICULA)}")
        if not 0.0 < self.curriculum.stage1_fraction <= 1.0:
            errs.append(f"curriculum.stage1_fraction must be in (0, 1], got {self.curriculum.stage1_fraction}")
        a = self.algo
        if a.name not in registered_learners():  # eama/algo/registry.py
            errs.append(f"algo.name={a.name!r} unknown; expected one of {list(registered_learners())}")
        if self.collector.num_envs < 1:
            errs.append(f"collector.num_envs must be >= 1, got {self.collector.num_envs}")
        if self.collector.num_workers < 1:
            errs.append(f"collector.num_workers must be >= 1, got {self.collector.num_workers}")
        elif self.collector.num_envs % self.collector.num_workers:
            errs.append(f"collector.num_envs={self.collector.num_envs} must divide into num_workers={self.collector.num_workers}")
        if a.horizon < 1:
            errs.append(f"algo.horizon must be >= 1, got {a.horizon}")
        if a.mini_epochs < 1:
            errs.append(f"algo.mini_epochs must be >= 1, got {a.mini_epochs}")
        if a.minibatch_size < 1:
            errs.append(f"algo.minibatch_size must be >= 1, got {a.minibatch_size}")
        elif self.collector.num_envs >= 1 and a.minibatch_size > self.frames_per_batch:
            errs.append(
                f"algo.minibatch_size={a.minibatch_size} is larger than the batch "
                f"(collector.num_envs x algo.horizon = {self.collector.num_envs} x {a.horizon} = {self.frames_per_batch})"
            )
        for k in ("lr", "lr_min", "lr_max"):  # Adam with lr = inf or 1e6 turns every weight into NaN
            if not 0 < getattr(a, k) <= MAX_LR:  # also catches NaN and inf
                errs.append(f"algo.{k} must be a finite number in (0, {MAX_LR:g}], got {getattr(a, k)}")
        for k in ("clip_epsilon", "kl_threshold", "max_grad_norm", "reward_scale"):
            if not getattr(a, k) > 0:  # also catches NaN
                errs.append(f"algo.{k} must be > 0, got {getattr(a, k)}")
        for k in ("gamma", "lmbda"):
            if not 0 < getattr(a, k) <= 1:
                errs.append(f"algo.{k} must be in (0, 1], got {getattr(a, k)}")
        for k in ("critic_coeff", "entropy_coeff"):
            if not 0 <= getattr(a, k) < float("inf"):
                errs.append(f"algo.{k} must be >= 0 and finite, got {getattr(a, k)}")
        if not math.isfinite(a.reward_scale):
            errs.append(f"algo.reward_scale must be a finite number > 0, got {a.reward_scale}")
        if a.lr_min > a.lr_max:
            errs.append(f"algo.lr_min={a.lr_min} must not exceed algo.lr_max={a.lr_max}")
        elif a.lr_schedule == "adaptive":  # the adaptive rule keeps lr in [lr_min, lr_max]: it must start there
            for name, lr in [("algo.lr", a.lr)] + [(f"teams.{t}.lr", self.team(t).lr) for t in TEAMS]:
                if lr is not None and 0 < lr <= MAX_LR and not a.lr_min <= lr <= a.lr_max:
                    errs.append(f"{name}={lr} lies outside [algo.lr_min, algo.lr_max] = [{a.lr_min}, {a.lr_max}], "
                                "where the adaptive schedule keeps it; widen them or use algo.lr_schedule=fixed")
        if self.logger.print_every < 0:
            errs.append(f"logger.print_every must be >= 0 (0: off), got {self.logger.print_every}")
        if self.train.checkpoint_every < 0 or self.eval.every < 0:
            errs.append(f"train.checkpoint_every and eval.every must be >= 0 (0: off), got "
                        f"{self.train.checkpoint_every}, {self.eval.every}")
        errs += self._device_errors()
        if a.lr_schedule not in ("adaptive", "fixed"):
            errs.append(f"algo.lr_schedule={a.lr_schedule!r} unknown; expected 'adaptive' or 'fixed'")
        if a.loss_critic_type not in ("l2", "l1", "smooth_l1"):
            errs.append(f"algo.loss_critic_type={a.loss_critic_type!r} unknown; expected l2, l1 or smooth_l1")
        if self.train.torch_threads < 1 or self.train.update_threads < 1:
            errs.append(f"train.torch_threads and train.update_threads must be >= 1, got "
                        f"{self.train.torch_threads}, {self.train.update_threads}")
        if not 0 <= self.train.max_physics_reset_fraction <= 1:
            errs.append(f"train.max_physics_reset_fraction must be in [0, 1] (1: never stop), got "
                        f"{self.train.max_physics_reset_fraction}")
        if self.train.epochs < 1:
            errs.append(f"train.epochs must be >= 1, got {self.train.epochs}")
        if self.eval.episodes < 0 or self.eval.num_envs < 1:
            errs.append(f"eval.episodes must be >= 0 and eval.num_envs >= 1, got {self.eval.episodes}, {self.eval.num_envs}")
        if self.logger.wandb_mode not in ("offline", "online", "disabled"):
            errs.append(f"logger.wandb_mode={self.logger.wandb_mode!r} unknown; expected offline, online or disabled")
        if errs:  # one line, every problem named
            raise ConfigError("invalid configuration: " + "; ".join(errs))
        return self


def _model_options(arch: str, block: Any, where: str) -> Any:
    """The options dataclass of `arch` with `block` merged onto its defaults (unknown keys, bad types: ConfigError)."""
    try:
        merged = OmegaConf.merge(OmegaConf.structured(model_spec(arch).options), block or {})
        return OmegaConf.to_object(merged)
    except OmegaConfBaseException as err:
        raise ConfigError(f"invalid configuration: {where}: {err}".strip()) from None


ENV_SECTIONS = tuple(f.name for f in dataclasses.fields(EnvConfig)
                     if f.name not in ("num_ants", "num_bugs", "profile", "revision"))



def to_config(cfg: DictConfig | dict) -> Config:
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
    return obj.validate()


def hydra_model_defaults() -> dict:
    """The Hydra node `team_models` (first in conf/config.yaml's defaults): every team gets
    every registered arch's options block, its defaults from the options dataclass (their one source)."""
    opts = {arch: asdict(model_spec(arch).default_options()) for arch in registered_models()}
    return {"teams": {t: {a: dict(v) for a, v in opts.items()} for t in TEAMS}}


def store_hydra_model_defaults() -> None:
    """(Re)store the `team_models` node in Hydra's ConfigStore (before composing: picks up archs registered since)."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="team_models", node=hydra_model_defaults())



def from_dict(d: dict) -> Config:
    """Rebuild a Config from `Config.to_dict()` (checkpoints and config.json store the plain dict),
    including dicts written by older versions (`upgrade_config_dict`)."""
    return to_config(upgrade_config_dict(d, stored=True))
