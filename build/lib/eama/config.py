"""Typed configuration behind every Hydra group in eama/conf/.

Hydra composes the YAML; `to_config` merges it onto these dataclasses (OmegaConf structured
config: an unknown key or a wrongly typed value raises) and `Config.validate()` checks the
values (unknown scenario/arch/stage, num_envs < 1, minibatch larger than the batch, ...)
before any work starts. docs/training.md explains each choice.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Dict, List, Optional

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from eama.envs.config import REWARD_PRESETS, TEAMS, parse_scenario
from eama.envs.profiles import PROFILES
from eama.models import ARCHS
from eama.models.mlp import ACTIVATIONS as MLP_ACTIVATIONS

STAGES = tuple(REWARD_PRESETS)  # stage1, stage2, composite: a stage is a reward preset
CURRICULA = ("none", "two_stage")
MAX_LR = 1.0  # the largest learning rate accepted (Table 1: 3e-4; the adaptive rule stays within lr_max)


class ConfigError(ValueError):
    """A configuration value is invalid (raised before any work starts)."""


@dataclass
class ScenarioConfig:
    name: Optional[str] = None  # "{m}a{n}b"; derived from the counts when None
    num_ants: int = 2
    num_bugs: int = 1
    env: Dict[str, Any] = field(default_factory=dict)  # extra make_env overrides (see eama/envs config)

    @property
    def label(self) -> str:
        return f"{self.num_ants}a{self.num_bugs}b"


@dataclass
class MatConfig:
    d_model: int = 64
    n_heads: int = 1
    n_blocks: int = 1
    d_ff: int = 64
    std_init: float = 1.0


@dataclass
class MlpConfig:
    hidden: List[int] = field(default_factory=lambda: [128, 128])
    centralised_critic: bool = False
    std_init: float = 0.5
    activation: str = "elu"
    shared_trunk: bool = False


@dataclass
class TeamConfig:
    arch: str = "mat"
    stage: str = "composite"  # reward when this team does not follow the curriculum
    curriculum: bool = True  # follow the curriculum's stages (stage1 -> stage2)
    frozen: bool = False  # no updates (observation statistics frozen too)
    init_from: Optional[str] = None  # checkpoint path; this team's weights are loaded from it
    lr: Optional[float] = None  # per-team learning rate (None: algo.lr)
    mat: MatConfig = field(default_factory=MatConfig)
    mlp: MlpConfig = field(default_factory=MlpConfig)

    def model_kwargs(self) -> dict:
        """The options of this team's architecture (a third architecture gets none silently)."""
        if self.arch not in ("mat", "mlp"):
            raise ConfigError(f"teams.*.arch={self.arch!r} has no options block; expected one of ['mat', 'mlp']")
        return dict(asdict(getattr(self, self.arch)))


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
    formation: bool = True  # formation metrics (eama.formation) of the evaluation episodes, logged as eval/formation/*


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
    """Set by `+study=<name>` (eama/conf/study/, eama/study.py): where a study's runs live and which
    team configurations (matchups, `+matchup=<name>`) belong to it. name=None: an ordinary run."""

    name: Optional[str] = None
    root: str = "studies"  # eama/conf/config.yaml: studies/${experiment}
    title: str = ""
    opponent: str = ""  # the bugs every condition of the study faces, in words
    conditions: Dict[str, str] = field(default_factory=dict)  # matchup name -> label in figures and tables
    parts: List[str] = field(default_factory=list)  # a combined study: the studies whose folders it fills


@dataclass
class Config:
    experiment: str = "laptop"
    seed: int = 0
    profile: str = "authors"  # arena profile (eama.envs.profiles): authors | paper
    device: str = "cpu"
    run_dir: Optional[str] = None
    runs_root: str = "runs"
    resume: Optional[str] = None
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    teams: TeamsConfig = field(default_factory=TeamsConfig)
    algo: AlgoConfig = field(default_factory=AlgoConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    study: StudyConfig = field(default_factory=StudyConfig)

    # -- derived --------------------------------------------------------------------------
    @property
    def frames_per_batch(self) -> int:
        return self.collector.num_envs * self.algo.horizon

    def team(self, name: str) -> TeamConfig:
        return getattr(self.teams, name)

    def phases(self) -> list[dict]:
        """[{name, epochs, stages: {team: stage}}] in order; a team off the curriculum keeps its stage."""
        c, e = self.curriculum, self.train.epochs
        if c.name == "none" or not any(self.team(t).curriculum for t in TEAMS):  # nobody changes stage
            return [{"name": "main", "epochs": e, "stages": {t: self.team(t).stage for t in TEAMS}}]
        n1 = max(1, int(round(e * c.stage1_fraction)))
        out = []
        for name, epochs in (("stage1", n1), ("stage2", e - n1)):
            if epochs > 0:
                stages = {t: (name if self.team(t).curriculum else self.team(t).stage) for t in TEAMS}
                out.append({"name": name, "epochs": epochs, "stages": stages})
        return out

    def to_dict(self) -> dict:
        return asdict(self)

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
        if self.profile not in PROFILES:
            errs.append(f"profile={self.profile!r} unknown; expected one of {list(PROFILES)}")
        for t in TEAMS:
            tc = self.team(t)
            if tc.arch not in ARCHS:
                errs.append(f"teams.{t}.arch={tc.arch!r} unknown; expected one of {list(ARCHS)}")
            if tc.stage not in STAGES:
                errs.append(f"teams.{t}.stage={tc.stage!r} unknown; expected one of {list(STAGES)}")
            if tc.lr is not None and not 0 < tc.lr <= MAX_LR:  # also catches NaN and inf
                errs.append(f"teams.{t}.lr must be a finite number in (0, {MAX_LR:g}], got {tc.lr}")
            if tc.mat.d_model % max(tc.mat.n_heads, 1) != 0:
                errs.append(f"teams.{t}.mat.d_model={tc.mat.d_model} not divisible by n_heads={tc.mat.n_heads}")
            if min(tc.mat.n_heads, tc.mat.n_blocks, tc.mat.d_model, tc.mat.d_ff) < 1:
                errs.append(f"teams.{t}.mat: d_model, n_heads, n_blocks and d_ff must be >= 1, got {tc.mat}")
            if not tc.mlp.hidden or min(tc.mlp.hidden) < 1:
                errs.append(f"teams.{t}.mlp.hidden must be a non-empty list of widths >= 1, got {tc.mlp.hidden}")
            if tc.mlp.activation not in MLP_ACTIVATIONS:
                errs.append(f"teams.{t}.mlp.activation={tc.mlp.activation!r} unknown; expected one of "
                            f"{sorted(MLP_ACTIVATIONS)}")
            if not tc.mlp.std_init > 0:
                errs.append(f"teams.{t}.mlp.std_init must be > 0, got {tc.mlp.std_init}")
            if tc.mlp.shared_trunk and tc.mlp.centralised_critic:
                errs.append(f"teams.{t}.mlp: shared_trunk and centralised_critic exclude each other")
        if self.curriculum.name not in CURRICULA:
            errs.append(f"curriculum={self.curriculum.name!r} unknown; expected one of {list(CURRICULA)}")
        if not 0.0 < self.curriculum.stage1_fraction <= 1.0:
            errs.append(f"curriculum.stage1_fraction must be in (0, 1], got {self.curriculum.stage1_fraction}")
        a = self.algo
        if a.name != "ppo":
            errs.append(f"algo={a.name!r} unknown; expected 'ppo'")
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
        if self.train.checkpoint_every < 0 or self.eval.every < 0:
            errs.append(f"train.checkpoint_every and eval.every must be >= 0 (0: off), got "
                        f"{self.train.checkpoint_every}, {self.eval.every}")
        if self.device != "cpu":
            errs.append(f"device={self.device!r}: models, learner and arena run on the CPU in this version "
                        "(no GPU path is built or tested); use device=cpu")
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


def to_config(cfg: DictConfig | dict) -> Config:
    """Merge a composed Hydra config onto `Config`; unknown keys / bad types raise ConfigError."""
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    cfg = {k: v for k, v in dict(cfg).items() if k != "hydra"}
    schema = OmegaConf.structured(Config)
    try:
        merged = OmegaConf.merge(schema, cfg)
        obj: Config = OmegaConf.to_object(merged)  # type: ignore[assignment]
    except OmegaConfBaseException as err:
        raise ConfigError(f"invalid configuration: {err}".strip()) from None
    return obj.validate()


def from_dict(d: dict) -> Config:
    """Rebuild a Config from `Config.to_dict()` (checkpoints store the plain dict)."""
    from eama.checkpoint import LEGACY_PROFILE

    if "profile" not in d:  # written before arena profiles existed
        d = {**d, "profile": LEGACY_PROFILE}
    return to_config(d)
