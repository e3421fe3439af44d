"""The sections of the run configuration (one per Hydra group in conf/), each with the checks of
its own values. eama.schema.config composes them into Config, whose `validate` adds the checks
that span sections (the batch the minibatch splits, the team rates the schedule bounds, the arena)."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Dict, List, Optional

from eama.algo.registry import registered_learners
from eama.envs.config import parse_scenario
from eama.envs.settings import REWARD_PRESETS
from eama.models.registry import UnknownModelError, model_spec, registered_models

REWARDS = tuple(REWARD_PRESETS)  # stage1, stage2, composite: the reward presets a team trains on
CURRICULA = ("none", "two_stage")
MAX_LR = 1.0  # the largest learning rate accepted (Table 1: 3e-4; the adaptive rule stays within lr_max)


class ConfigError(ValueError):
    """A configuration value is invalid (raised before any work starts)."""


def _bad_lr(lr: float) -> bool:
    return not 0 < lr <= MAX_LR  # also catches NaN and inf


@dataclass
class ScenarioConfig:
    name: Optional[str] = None  # "{m}a{n}b"; derived from the counts when None
    num_ants: int = 2
    num_bugs: int = 1

    @property
    def label(self) -> str:
        return f"{self.num_ants}a{self.num_bugs}b"

    def errors(self) -> list[str]:
        errs = []
        if self.num_ants < 1 or self.num_bugs < 1:
            errs.append(f"scenario needs >= 1 ant and >= 1 bug, got num_ants={self.num_ants}, num_bugs={self.num_bugs}")
        if self.name is not None:
            try:
                counts = parse_scenario(self.name)
            except ValueError as err:
                errs.append(str(err))
            else:
                if counts != (self.num_ants, self.num_bugs):
                    errs.append(f"scenario.name={self.name!r} disagrees with num_ants={self.num_ants}, "
                                f"num_bugs={self.num_bugs}")
        return errs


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

    def errors(self, where: str) -> list[str]:
        """The problems of this team's settings, each named from `where` (e.g. "teams.ants")."""
        errs = []
        if self.arch not in registered_models():
            errs.append(f"{where}.arch={self.arch!r} unknown; expected one of {list(registered_models())}")
        if self.reward not in REWARDS:
            errs.append(f"{where}.reward={self.reward!r} unknown; expected one of {list(REWARDS)}")
        if self.lr is not None and _bad_lr(self.lr):
            errs.append(f"{where}.lr must be a finite number in (0, {MAX_LR:g}], got {self.lr}")
        for arch, opts in self.options.items():
            if hasattr(opts, "validate"):
                errs.extend(opts.validate(f"{where}.{arch}"))
        return errs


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

    def errors(self, num_envs: int, team_lrs: dict[str, Optional[float]]) -> list[str]:
        """The learner's settings, checked against the batch it splits (`num_envs` x horizon frames)
        and the per-team rates {"teams.<team>.lr": lr} its schedule bounds."""
        errs = []
        if self.name not in registered_learners():  # eama/algo/registry.py
            errs.append(f"algo.name={self.name!r} unknown; expected one of {list(registered_learners())}")
        errs += self._batch_errors(num_envs)
        for k in ("lr", "lr_min", "lr_max"):  # Adam with lr = inf or 1e6 turns every weight into NaN
            if _bad_lr(getattr(self, k)):
                errs.append(f"algo.{k} must be a finite number in (0, {MAX_LR:g}], got {getattr(self, k)}")
        for k in ("clip_epsilon", "kl_threshold", "max_grad_norm", "reward_scale"):
            if not getattr(self, k) > 0:  # also catches NaN
                errs.append(f"algo.{k} must be > 0, got {getattr(self, k)}")
        for k in ("gamma", "lmbda"):
            if not 0 < getattr(self, k) <= 1:
                errs.append(f"algo.{k} must be in (0, 1], got {getattr(self, k)}")
        for k in ("critic_coeff", "entropy_coeff"):
            if not 0 <= getattr(self, k) < float("inf"):
                errs.append(f"algo.{k} must be >= 0 and finite, got {getattr(self, k)}")
        if not math.isfinite(self.reward_scale):
            errs.append(f"algo.reward_scale must be a finite number > 0, got {self.reward_scale}")
        errs += self._schedule_errors(team_lrs)
        if self.loss_critic_type not in ("l2", "l1", "smooth_l1"):
            errs.append(f"algo.loss_critic_type={self.loss_critic_type!r} unknown; expected l2, l1 or smooth_l1")
        return errs

    def _batch_errors(self, num_envs: int) -> list[str]:
        errs = []
        for k in ("horizon", "mini_epochs"):
            if getattr(self, k) < 1:
                errs.append(f"algo.{k} must be >= 1, got {getattr(self, k)}")
        if self.minibatch_size < 1:
            errs.append(f"algo.minibatch_size must be >= 1, got {self.minibatch_size}")
        elif num_envs >= 1 and self.minibatch_size > num_envs * self.horizon:
            errs.append(f"algo.minibatch_size={self.minibatch_size} is larger than the batch (collector.num_envs x "
                        f"algo.horizon = {num_envs} x {self.horizon} = {num_envs * self.horizon})")
        return errs

    def _schedule_errors(self, team_lrs: dict[str, Optional[float]]) -> list[str]:
        errs = []
        if self.lr_min > self.lr_max:
            errs.append(f"algo.lr_min={self.lr_min} must not exceed algo.lr_max={self.lr_max}")
        elif self.lr_schedule == "adaptive":  # the adaptive rule keeps lr in [lr_min, lr_max]: it must start there
            for name, lr in {"algo.lr": self.lr, **team_lrs}.items():
                if lr is not None and not _bad_lr(lr) and not self.lr_min <= lr <= self.lr_max:
                    errs.append(f"{name}={lr} lies outside [algo.lr_min, algo.lr_max] = [{self.lr_min}, {self.lr_max}], "
                                "where the adaptive schedule keeps it; widen them or use algo.lr_schedule=fixed")
        if self.lr_schedule not in ("adaptive", "fixed"):
            errs.append(f"algo.lr_schedule={self.lr_schedule!r} unknown; expected 'adaptive' or 'fixed'")
        return errs


@dataclass
class CollectorConfig:
    num_envs: int = 64
    num_workers: int = 1
    check_memory: bool = True  # refuse a batch that cannot fit in this machine's memory (eama.training.guards)

    def errors(self) -> list[str]:
        errs = []
        if self.num_envs < 1:
            errs.append(f"collector.num_envs must be >= 1, got {self.num_envs}")
        if self.num_workers < 1:
            errs.append(f"collector.num_workers must be >= 1, got {self.num_workers}")
        elif self.num_envs % self.num_workers:
            errs.append(f"collector.num_envs={self.num_envs} must divide into num_workers={self.num_workers}")
        return errs


@dataclass
class CurriculumConfig:
    name: str = "two_stage"
    stage1_fraction: float = 0.5
    reset_optimizer: bool = True

    def errors(self) -> list[str]:
        errs = []
        if self.name not in CURRICULA:
            errs.append(f"curriculum={self.name!r} unknown; expected one of {list(CURRICULA)}")
        if not 0.0 < self.stage1_fraction <= 1.0:
            errs.append(f"curriculum.stage1_fraction must be in (0, 1], got {self.stage1_fraction}")
        return errs


@dataclass
class TrainConfig:
    epochs: int = 800
    checkpoint_every: int = 25
    torch_threads: int = 1
    update_threads: int = 2
    max_physics_reset_fraction: float = 0.5  # stop when more of an epoch's world-steps diverge than this

    def errors(self) -> list[str]:  # checkpoint_every: checked with eval.every (Config.validate)
        errs = []
        if self.torch_threads < 1 or self.update_threads < 1:
            errs.append(f"train.torch_threads and train.update_threads must be >= 1, got "
                        f"{self.torch_threads}, {self.update_threads}")
        if not 0 <= self.max_physics_reset_fraction <= 1:
            errs.append(f"train.max_physics_reset_fraction must be in [0, 1] (1: never stop), got "
                        f"{self.max_physics_reset_fraction}")
        if self.epochs < 1:
            errs.append(f"train.epochs must be >= 1, got {self.epochs}")
        return errs


@dataclass
class EvalConfig:
    episodes: int = 16
    num_envs: int = 16
    every: int = 0
    video: bool = True
    formation: bool = True  # formation metrics (eama.evaluation.formation) of the evaluation episodes, logged as eval/formation/*

    def errors(self) -> list[str]:  # every: checked with train.checkpoint_every (Config.validate)
        if self.episodes < 0 or self.num_envs < 1:
            return [f"eval.episodes must be >= 0 and eval.num_envs >= 1, got {self.episodes}, {self.num_envs}"]
        return []


@dataclass
class LoggerConfig:
    csv: bool = True
    wandb: bool = True
    wandb_mode: str = "offline"
    project: str = "eama"
    progress_bar: bool = True
    print_every: int = 0

    def errors(self) -> list[str]:
        errs = []
        if self.print_every < 0:
            errs.append(f"logger.print_every must be >= 0 (0: off), got {self.print_every}")
        if self.wandb_mode not in ("offline", "online", "disabled"):
            errs.append(f"logger.wandb_mode={self.wandb_mode!r} unknown; expected offline, online or disabled")
        return errs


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
