"""The options of an attribution run (AttributionConfig), checked field by field on construction.

MODE_DEFAULTS: what an unset `episodes` / `keep_every` / `max_samples` means per mode; UNUSED: the
options a mode does not read (refused when set). eama.attribution.pipeline runs a config.
"""
from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass, field
from pathlib import Path

MODES = ("single", "case", "aggregate")
# What an unset (None) `episodes` / `keep_every` / `max_samples` means, per mode. single: the paper's
# N = 1024 envs at one step. aggregate: bounded by default (64 episodes, every 10th step, at most
# 2048 rows drawn at random: ~2.5 CPU-minutes at S = 50); max_samples=0 means no cap.
MODE_DEFAULTS = {"single": {"episodes": 1024, "keep_every": 1, "max_samples": 0},
                 "case": {"episodes": 1, "keep_every": 1, "max_samples": 0},
                 "aggregate": {"episodes": 64, "keep_every": 10, "max_samples": 2048}}

# Integer options: (smallest allowed value, what it means / what the bound is for).
INT_OPTIONS = {
    "episodes": (1, "parallel episodes of the rollout"), "seed": (0, "rollout / subsampling seed"),
    "steps": (1, "IG quadrature steps"), "keep_every": (1, "keep every k-th timestep"),
    "max_steps": (0, "0: until every episode ends"), "max_samples": (0, "0: no cap"),
    "step": (0, "the decision step of single mode"), "case_env": (0, "env index of the case study"),
    "batch_size": (1, "samples per stage call"), "stage1_chunk": (1, "path points per forward"),
    "stage3_chunk": (1, "path points per forward"), "threads": (0, "0: torch's default"),
    "deletion_random": (1, "random draws per deletion check"),
}
BOOL_OPTIONS = ("stage3", "deterministic", "figures", "render", "progress")
# The options a mode does not read: set to anything but their default they would do nothing, so they are refused.
UNUSED = {"single": ("keep_every", "max_samples", "max_steps", "case_env"),
          "case": ("episodes", "keep_every", "max_samples", "step"),
          "aggregate": ("step", "case_env")}


class AttributionError(ValueError):
    """A bad configuration or a request the checkpoint's episodes cannot meet (one-line message)."""


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


@dataclass
class AttributionConfig:
    """Every option of an attribution run. `episodes`, `keep_every`, `max_samples` left None take
    the mode's defaults (MODE_DEFAULTS; the ones taken are listed in `mode_defaults_used` and stated
    in the output). Construction checks every field: a bad one raises AttributionError (a
    ValueError) naming it, the value and what is expected, before any work."""

    checkpoint: str | Path = ""  # an eama-checkpoint-v1 file or a run folder (required by `run`)
    team: str = "ants"
    mode: str = "aggregate"  # single | case | aggregate
    episodes: int | None = None
    seed: int = 0
    steps: int = 50  # IG quadrature steps
    rule: str = "riemann_right"  # eama.attribution.quadrature.RULES
    keep_every: int | None = None
    max_steps: int = 0  # 0: until every episode ends
    max_samples: int | None = None  # 0: no cap
    step: int = 100  # single mode's decision step
    case_env: int = 0
    batch_size: int = 1024
    stage1_chunk: int = 8192
    stage3_chunk: int = 512
    stage3: bool = True
    deterministic: bool = True  # mean actions in the rollout
    figures: bool = True
    render: bool = False  # case mode: offscreen MuJoCo frames
    out: str | Path = ""  # "": attribution_out/<run>[-<checkpoint>]_<team>_<mode> (out_dir)
    dtype: str = "float32"  # or float64
    threads: int = 0  # 0: torch's default
    progress: bool = True
    deletion_random: int = 8
    deletion_k: list[int] = field(default_factory=lambda: [1, 2, 3])  # empty: no deletion check
    mode_defaults_used: list[str] = field(default_factory=list, init=False, compare=False)  # provenance

    def __post_init__(self):
        if self.mode not in MODE_DEFAULTS:
            raise AttributionError(f"unknown mode {self.mode!r}; expected single, case or aggregate")
        for k, v in MODE_DEFAULTS[self.mode].items():
            if getattr(self, k) is None:
                setattr(self, k, v)
                self.mode_defaults_used.append(k)
        self.validate()

    def validate(self) -> None:
        """Check every field's type and range (normalising numpy integers to int and tuples to lists)."""
        for key, (lo, what) in INT_OPTIONS.items():
            v = getattr(self, key)
            if not _is_int(v) or v < lo:
                raise AttributionError(f"{key} must be an integer >= {lo} ({what}), got {v!r}")
            setattr(self, key, int(v))
        ks = self.deletion_k
        if not isinstance(ks, (list, tuple)) or not all(_is_int(k) and k >= 1 for k in ks):
            raise AttributionError(f"deletion_k must be a list of integers >= 1 (logits replaced by the deletion check; "
                                   f"empty: no check), got {ks!r}")
        self.deletion_k = [int(k) for k in ks]
        for key in BOOL_OPTIONS:
            if not isinstance(getattr(self, key), bool):
                raise AttributionError(f"{key} must be true or false, got {getattr(self, key)!r}")
        from eama.attribution.quadrature import RULES
        if self.rule not in RULES:
            raise AttributionError(f"rule must be one of {', '.join(RULES)}, got {self.rule!r}")
        if self.rule == "trapezoid" and self.steps < 2:
            raise AttributionError(f"steps must be an integer >= 2 with rule=trapezoid, got {self.steps!r}")
        if self.dtype not in ("float32", "float64"):
            raise AttributionError(f"dtype must be float32 or float64, got {self.dtype!r}")
        for key in ("checkpoint", "team", "out"):
            if not isinstance(getattr(self, key), (str, Path)):
                raise AttributionError(f"{key} must be a string, got {getattr(self, key)!r}")
        fields = {f.name: f.default for f in dataclasses.fields(self)}
        unused = [f"{k}={getattr(self, k)}" for k in UNUSED[self.mode]
                  if getattr(self, k) != MODE_DEFAULTS[self.mode].get(k, fields[k])]
        if unused:
            raise AttributionError(f"{', '.join(unused)} {'does' if len(unused) == 1 else 'do'} nothing in "
                                   f"mode={self.mode}, which does not read "
                                   f"{', '.join(UNUSED[self.mode])}: drop them (or pick the mode that reads them)")

    def require_checkpoint(self) -> None:
        if not self.checkpoint:
            raise AttributionError("checkpoint=PATH is required (an eama-checkpoint-v1 file or a run folder)")

    @classmethod
    def from_dict(cls, options: dict) -> AttributionConfig:
        """From a dict of field values (e.g. parsed key=value pairs, or meta["config"] of a run:
        its `mode_defaults_used` is kept); an unknown key is an error."""
        names = [f.name for f in dataclasses.fields(cls) if f.init]
        unknown = sorted(set(options) - set(names) - {"mode_defaults_used"})
        if unknown:
            raise AttributionError(f"unknown option(s) {unknown}; expected some of {', '.join(names)}")
        cfg = cls(**{k: v for k, v in options.items() if k in names})
        if options.get("mode_defaults_used"):
            cfg.mode_defaults_used = list(options["mode_defaults_used"])
        return cfg

    @classmethod
    def defaults(cls) -> dict:
        """{field: default} of the options a caller sets (None: the mode's default)."""
        out = {}
        for f in dataclasses.fields(cls):
            if f.init:
                out[f.name] = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        return out

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def settings(self):
        """The stage settings (eama.attribution.runner.StageSettings) of this configuration."""
        from eama.attribution.runner import StageSettings
        return StageSettings(steps=self.steps, rule=self.rule, stage1_chunk=self.stage1_chunk,
                             stage3_chunk=self.stage3_chunk, batch_size=self.batch_size, stage3=self.stage3,
                             deletion_random=self.deletion_random, deletion_k=tuple(self.deletion_k))

    def out_dir(self) -> Path:
        """`out`, or attribution_out/<run>[-<checkpoint>]_<team>_<mode>: named after the run folder, since
        every run's checkpoint is checkpoints/last.pt."""
        from eama.storage.checkpoint import run_label
        return Path(self.out or f"attribution_out/{run_label(self.checkpoint)}_{self.team}_{self.mode}")
