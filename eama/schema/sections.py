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
from eama.schema.defaults import default, defaults_of

REWARDS = tuple(REWARD_PRESETS)  # stage1, stage2, composite: the reward presets a team trains on
CURRICULA = ("none", "two_stage")
VALUE_STATS = ("values_and_returns", "returns")  # what algo.value_stats may say the value statistics merge
MAX_LR = 1.0  # the largest learning rate accepted (Table 1: 3e-4; the adaptive rule stays within lr_max)


class ConfigError(ValueError):
    """A configuration value is invalid (raised before any work starts)."""


def _bad_lr(lr: float) -> bool:
    return not 0 < lr <= MAX_LR  # also catches NaN and inf


@dataclass
class ScenarioConfig:
    name: Optional[str] = default('scenario.name')  # "{m}a{n}b"; derived from the counts when None
    num_ants: int = default('scenario.num_ants')
    num_bugs: int = default('scenario.num_bugs')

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

    arch: str = default('teams.ants.arch')
    reward: str = default('teams.ants.reward')  # reward preset when this team does not follow the curriculum
    curriculum: bool = default('teams.ants.curriculum')  # follow the curriculum's phases (stage1 -> stage2)
    frozen: bool = default('teams.ants.frozen')  # no updates (observation statistics frozen too)
    init_from: Optional[str] = default('teams.ants.init_from')  # checkpoint path; this team's weights are loaded from it
    lr: Optional[float] = default('teams.ants.lr')  # per-team learning rate (None: algo.lr)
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
    name: str = default('algo.name')
    lr: float = default('algo.lr')
    gamma: float = default('algo.gamma')
    lmbda: float = default('algo.lmbda')
    clip_epsilon: float = default('algo.clip_epsilon')
    entropy_coeff: float = default('algo.entropy_coeff')
    critic_coeff: float = default('algo.critic_coeff')
    max_grad_norm: float = default('algo.max_grad_norm')
    horizon: int = default('algo.horizon')
    mini_epochs: int = default('algo.mini_epochs')
    minibatch_size: int = default('algo.minibatch_size')
    kl_threshold: float = default('algo.kl_threshold')
    lr_schedule: str = default('algo.lr_schedule')
    lr_min: float = default('algo.lr_min')
    lr_max: float = default('algo.lr_max')
    normalize_advantage: bool = default('algo.normalize_advantage')
    value_norm: bool = default('algo.value_norm')
    value_norm_clip: Optional[float] = default('algo.value_norm_clip')  # clamp of standardised values and targets
    value_stats: str = default('algo.value_stats')  # values_and_returns (rl_games) | returns: what the statistics merge
    clip_value: bool = default('algo.clip_value')
    smooth_clamp: bool = default('algo.smooth_clamp')  # the surrogate's ratio smoothly clamped (rl_games use_smooth_clamp)
    loss_critic_type: str = default('algo.loss_critic_type')
    truncation_bootstrap: str = default('algo.truncation_bootstrap')  # before: gamma V(s_t), after: gamma V(s_t+1)
    reward_scale: float = default('algo.reward_scale')  # rewards x this before GAE (rl_games reward_shaper.scale_value; the authors' 0.01)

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
        if self.value_norm_clip is not None and not (math.isfinite(self.value_norm_clip) and self.value_norm_clip > 0):
            errs.append(f"algo.value_norm_clip must be a number > 0 or null (no clamp), got {self.value_norm_clip}")
        if self.value_stats not in VALUE_STATS:
            errs.append(f"algo.value_stats={self.value_stats!r} unknown; expected 'values_and_returns' (the batch's "
                        "old values, then its returns: rl_games, the authors') or 'returns' (the returns only)")
        errs += self._schedule_errors(team_lrs)
        if self.truncation_bootstrap not in ("before", "after"):
            errs.append(f"algo.truncation_bootstrap={self.truncation_bootstrap!r} unknown; expected 'before' "
                        "(gamma V(s_t), the authors' rl_games) or 'after' (gamma V(s_t+1))")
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
    num_envs: int = default('collector.num_envs')
    num_workers: int = default('collector.num_workers')
    check_memory: bool = default('collector.check_memory')  # refuse a batch that cannot fit in this machine's memory (eama.training.guards)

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
    name: str = default('curriculum.name')
    stage1_fraction: float = default('curriculum.stage1_fraction')
    reset_optimizer: bool = default('curriculum.reset_optimizer')

    def errors(self) -> list[str]:
        errs = []
        if self.name not in CURRICULA:
            errs.append(f"curriculum={self.name!r} unknown; expected one of {list(CURRICULA)}")
        if not 0.0 < self.stage1_fraction <= 1.0:
            errs.append(f"curriculum.stage1_fraction must be in (0, 1], got {self.stage1_fraction}")
        return errs


@dataclass
class TrainConfig:
    epochs: int = default('train.epochs')
    checkpoint_every: int = default('train.checkpoint_every')
    torch_threads: int = default('train.torch_threads')
    update_threads: int = default('train.update_threads')
    max_physics_reset_fraction: float = default('train.max_physics_reset_fraction')  # stop above this share of diverged world-steps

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
    episodes: int = default('eval.episodes')
    num_envs: int = default('eval.num_envs')
    every: int = default('eval.every')
    video: bool = default('eval.video')
    formation: bool = default('eval.formation')  # formation metrics of the evaluation episodes (eval/formation/*)

    def errors(self) -> list[str]:  # every: checked with train.checkpoint_every (Config.validate)
        if self.episodes < 0 or self.num_envs < 1:
            return [f"eval.episodes must be >= 0 and eval.num_envs >= 1, got {self.episodes}, {self.num_envs}"]
        return []


@dataclass
class LoggerConfig:
    csv: bool = default('logger.csv')
    wandb: bool = default('logger.wandb')
    wandb_mode: str = default('logger.wandb_mode')
    project: str = default('logger.project')
    progress_bar: bool = default('logger.progress_bar')
    print_every: int = default('logger.print_every')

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

    name: Optional[str] = default('study.name')
    root: Optional[str] = default('study.root')  # None: studies/<experiment> (Config.__post_init__)
    title: str = default('study.title')
    opponent: str = default('study.opponent')  # the bugs every condition of the study faces, in words
    conditions: Dict[str, str] = field(default_factory=defaults_of('study.conditions'))  # matchup name -> label in figures and tables
    parts: List[str] = field(default_factory=defaults_of('study.parts'))  # a combined study: the studies whose folders it fills
