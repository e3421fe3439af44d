"""The attribution pipeline as a library: a typed configuration, samples, and one `run`.

    from eama.attribution.pipeline import AttributionConfig, run
    result = run(AttributionConfig(checkpoint="runs/x", team="ants", mode="aggregate", steps=50))
    result.arrays["stage1"], result.meta["diagnostics"], result.out  # also written to result.out

Modes (`mode=`): `single` one decision step (`step`) across `episodes` parallel envs (default
N = 1024, as the paper); `case` one episode (env `case_env`), six snapshots uniformly over its
length (`render=True` draws them offscreen, else a schematic); `aggregate` all timesteps of
`episodes` episodes, or every `keep_every`-th, optionally capped at `max_samples` rows drawn at
random (bounded defaults: 64 episodes, every 10th step, at most 2048 rows). `single`,
`case_study`, `aggregate` are `run` with the mode set. Rollouts run in the arena the checkpoint
was trained in (its config.env overrides). `run(config, samples=Samples(...))` skips the
environment. The stages that run are the registered ones (eama.attribution.runner.STAGES).

Writes OUT/attribution_<mode>.npz (arrays + JSON meta), figures (PNG), summary.txt, meta.json.
`eama.attribute` is the key=value command line over this module.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import numbers
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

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


@dataclass
class Samples:
    """The rows to attribute: obs / baseline [M, n, F], alive [M, n], the sentence that says how they
    were drawn, and extra meta (e.g. `steps`). `frames`: rendered snapshots (case mode figures);
    `keep_obs`: save the observations as `sample_obs` (single mode)."""
    obs: torch.Tensor
    baseline: torch.Tensor
    alive: torch.Tensor
    description: str
    extra: dict = field(default_factory=dict)
    frames: list | None = None
    keep_obs: bool = False

    @classmethod
    def of(cls, samples) -> Samples:
        """A Samples, or the tuple (obs, baseline, alive, description, extra) with optional private
        extra keys `_frames` / `_keep_obs`."""
        if isinstance(samples, Samples):
            return samples
        obs, base, alive, desc, extra = samples
        extra = dict(extra)
        return cls(obs, base, alive, desc, extra, extra.pop("_frames", None), extra.pop("_keep_obs", False))


@dataclass
class AttributionResult:
    """Arrays (means per stage, stacked per snapshot in case mode), meta (config, subsampling,
    diagnostics, timings; also meta.json), the output folder, summary text, observation labels.
    Unpacks as `arrays, meta, out = result`."""
    arrays: dict[str, np.ndarray]
    meta: dict
    out: Path
    summary: str
    labels: list
    config: AttributionConfig

    def __iter__(self):
        return iter((self.arrays, self.meta, self.out))


def _timer(times: dict):
    @contextmanager
    def tick(name):
        t0 = time.perf_counter()
        yield
        times[name] = times.get(name, 0.0) + time.perf_counter() - t0
    return tick


def obs_label_sets(ckpt: dict, team: str, model) -> list:
    """Observation labels (eama.attribution.layout.ObsLabels) of every agent of the team."""
    from eama.attribution.layout import obs_labels
    return [obs_labels(ckpt["num_ants"], ckpt["num_bugs"], team, a, model.obs_dim) for a in range(model.n_agents)]


def collect_samples(config: AttributionConfig, ckpt: dict) -> Samples:
    """The rows of the config's mode, from env rollouts in the checkpoint's arena."""
    from eama.attribution.rollout import collect
    from eama.storage.checkpoint import env_overrides
    cfg = config
    rng = np.random.default_rng(cfg.seed)
    team = cfg.team
    env = env_overrides(ckpt)  # the arena the checkpoint was trained in
    if cfg.mode == "single":
        t = cfg.step
        ro = collect(ckpt, team, cfg.episodes, seed=cfg.seed, max_steps=t + 1, keep_every=max(t, 1),
                     deterministic=cfg.deterministic, progress=cfg.progress, **env)
        row = int((ro.steps == t).nonzero()[0]) if (ro.steps == t).any() else None
        if row is None:
            raise AttributionError(f"step {t} was not reached: every episode ended before it (longest "
                                   f"{int(ro.lengths.max())} steps in this arena, overrides {env or 'none'}); "
                                   "choose a smaller step=")
        ok = ro.valid[row]
        if not ok.any():
            raise AttributionError(f"every episode ended before step {t}; choose a smaller step=")
        desc = (f"single decision step t={t} across {int(ok.sum())} of {cfg.episodes} envs (others had ended)"
                + (" [default N=1024]" if "episodes" in cfg.mode_defaults_used else ""))
        return Samples(ro.obs[row][ok], ro.start_obs[ok], ro.alive[row][ok], desc, {"steps": [t]}, keep_obs=True)
    if cfg.mode == "case":
        e = cfg.case_env
        ro = collect(ckpt, team, max(e + 1, 1), seed=cfg.seed, max_steps=cfg.max_steps or None, keep_every=1,
                     deterministic=cfg.deterministic, progress=cfg.progress, record_env=e, **env)
        from eama.envs.render import strip_indices
        length = int(ro.lengths[e])
        snaps = strip_indices(length, min(6, length))
        desc = f"case study: env {e} of seed {cfg.seed}, episode length {length}, snapshots at steps {snaps}"
        idx = torch.tensor(snaps)
        extra = {"steps": snaps, "length": length, "rendered": False}
        frames = None
        if cfg.render and cfg.figures:
            from eama.attribution.rollout import render_states
            try:
                frames = render_states(ckpt["scenario"], ro.states[idx], snaps, **env)
                extra["rendered"] = True
            except Exception as err:  # no GL context here: fall back to the schematic, say why
                extra["render_error"] = f"{type(err).__name__}: {err}"
                print(f"rendering failed ({extra['render_error']}); drawing schematics instead", file=sys.stderr)
        return Samples(ro.obs[idx, e], ro.start_obs[e].expand(len(snaps), -1, -1), ro.alive[idx, e], desc, extra,
                       frames=frames)
    # aggregate
    ro = collect(ckpt, team, cfg.episodes, seed=cfg.seed, max_steps=cfg.max_steps or None,
                 keep_every=cfg.keep_every, deterministic=cfg.deterministic, progress=cfg.progress, **env)
    obs, base, alive, steps, _ = ro.flat()
    total = obs.shape[0]
    desc = (f"aggregate over {cfg.episodes} episodes (lengths {int(ro.lengths.min())}-{int(ro.lengths.max())}), "
            f"every {cfg.keep_every}-th timestep: {total} (episode, timestep) rows")
    if cfg.max_samples and total > cfg.max_samples:
        pick = torch.from_numpy(rng.choice(total, cfg.max_samples, replace=False)).sort().values
        obs, base, alive = obs[pick], base[pick], alive[pick]
        desc += f", of which {cfg.max_samples} drawn uniformly at random (seed {cfg.seed})"
        steps = steps[pick]
    if cfg.mode_defaults_used:
        desc += " [bounded aggregate defaults: " + ", ".join(
            f"{k}={getattr(cfg, k)}" for k in cfg.mode_defaults_used) + "; set them to change]"
    at0 = int((steps == 0).sum())
    if cfg.stage3:
        desc += (f"; {at0} of them at t=0, where the observation is the Stage-3 baseline, are left out of "
                 "the Stage-3 means (their Stage-3 attribution is exactly zero)")
    return Samples(obs, base, alive, desc, {"episode_lengths": ro.lengths.tolist()})


def run(config: AttributionConfig, samples: Samples | tuple | None = None) -> AttributionResult:
    """Attribute per `config`, write the outputs to `config.out_dir()`, return them.

    samples: rows to attribute instead of env rollouts (Samples, or the tuple (obs, baseline,
    alive, description, extra)). Every registered stage runs (eama.attribution.runner.STAGES, in
    order; the summary and figures read the built-in ones' arrays, a new stage's arrays are saved
    beside them and its diagnostics merged into meta["diagnostics"]).
    Raises AttributionError for a missing checkpoint or an unreachable step, CheckpointError
    (eama.storage.checkpoint) for a missing/corrupt checkpoint or team, ValueError for a non-MAT team."""
    from eama.attribution.layout import agent_names, quat_groups
    from eama.attribution.runner import STAGES, Aggregate, run_batches, save_npz, strict_json
    from eama.storage.checkpoint import env_overrides, load_checkpoint, mat_from_checkpoint

    if not isinstance(config, AttributionConfig):
        raise TypeError(f"config must be an AttributionConfig, got {type(config).__name__}")
    cfg = config
    cfg.require_checkpoint()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    ckpt = load_checkpoint(cfg.checkpoint, teams=[cfg.team])  # CheckpointError if missing/corrupt
    trained, init = mat_from_checkpoint(ckpt, cfg.team)
    out = cfg.out_dir()
    if out.exists() and not out.is_dir():
        raise AttributionError(f"out={str(out)!r} is a file; expected a folder (made if missing)")
    t0 = time.perf_counter()
    smp = Samples.of(samples) if samples is not None else collect_samples(cfg, ckpt)
    t_roll = time.perf_counter() - t0
    replace_result(out)
    groups = quat_groups(ckpt["num_ants"], ckpt["num_bugs"], cfg.team, trained.obs_dim)
    st = cfg.settings()
    stage_names = list(STAGES)
    times: dict[str, float] = {}
    bar = None
    if cfg.progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=smp.obs.shape[0], desc="attribution", unit="sample")
    dtype = getattr(torch, cfg.dtype)
    trained, init = trained.to(dtype), init.to(dtype)  # float64: completeness checks below float32 rounding
    obs, base, alive = smp.obs.to(dtype), smp.baseline.to(dtype), smp.alive
    if cfg.mode == "case":  # per snapshot, no averaging across snapshots
        per = []
        for s in range(obs.shape[0]):
            agg = Aggregate(trained, st, stage_names)
            agg.add(trained, init, obs[s:s + 1], base[s:s + 1], alive[s:s + 1], groups, _timer(times))
            per.append((agg.arrays(), agg.diagnostics()))
            if bar is not None:
                bar.update(1)
        arrays = {k: np.stack([p[0][k] for p in per]) for k in per[0][0]}
        diag = {"per_snapshot": [p[1] for p in per]}
        arrays["snapshot_obs"] = obs.numpy()
    else:
        agg = run_batches(trained, init, obs, base, alive, st, groups, progress=bar, timer=_timer(times),
                          stages=stage_names)
        arrays, diag = agg.arrays(), agg.diagnostics()
        if smp.keep_obs:  # single mode: the attributed observations (one step of N envs) beside the results
            arrays["sample_obs"] = obs.numpy()
    if bar is not None:
        bar.close()
    agents = agent_names(cfg.team, trained.n_agents)
    meta = {"config": cfg.to_dict(), "checkpoint_path": ckpt["_path"], "env_overrides": env_overrides(ckpt),
            "scenario": ckpt["scenario"], "num_ants": ckpt["num_ants"], "num_bugs": ckpt["num_bugs"],
            "agents": agents, "samples": int(obs.shape[0]), "subsampling": smp.description, **smp.extra,
            "quat_groups": groups, "stages": stage_names, "seconds": {"rollout": t_roll, **times}, "diagnostics": diag,
            "index_convention": "arrays 0-based [.., h, i(query), j(key), ..]; labels w_ij 1-based as in the paper",
            "stage3_terms": "stage3_via_q[h,i,j,d,f]: to obs feature f of agent i (query, through q_i); "
                            "stage3_via_k: to obs feature f of agent j (key, through k_j)"}
    from eama.attribution.outputs import result_files, summary_text, write_figures
    save_npz(out / result_files(meta)[0], arrays, meta)
    (out / "meta.json").write_text(strict_json(meta, indent=1))
    labels = obs_label_sets(ckpt, cfg.team, trained)
    text = summary_text(arrays, meta, labels)
    (out / "summary.txt").write_text(text)
    if cfg.figures:
        write_figures(arrays, meta, out, labels, obs=obs, frames=smp.frames)
    return AttributionResult(arrays, meta, out, text, labels, cfg)


def replace_result(out: Path) -> None:
    """Make `out`, or clear the result an earlier run left there (said so; other files are left), so
    that no figure of it stays beside the new one's (a run with stage3=false writes no stage-3 figures)."""
    from eama.attribution.outputs import result_files
    old: list[Path] = []
    was = "?"
    with contextlib.suppress(OSError, ValueError, KeyError, TypeError, AttributeError):  # no (readable) meta.json: no earlier result
        meta = json.loads((out / "meta.json").read_text())
        was = meta.get("checkpoint_path", "?")
        old = [out / f for f in result_files(meta) if (out / f).is_file()]
    if old:
        print(f"eama.attribute: replacing the earlier result in {out} (of {was}): {len(old)} files", file=sys.stderr)
        for f in old:
            f.unlink()
    out.mkdir(parents=True, exist_ok=True)


def _run_mode(mode: str, config: AttributionConfig | None, options: dict[str, Any]) -> AttributionResult:
    if config is not None:
        if options:
            raise TypeError("pass either an AttributionConfig or options, not both")
        if config.mode != mode:
            raise AttributionError(f"mode must be {mode!r} here, got a config with mode {config.mode!r}")
        return run(config)
    return run(AttributionConfig(mode=mode, **options))


def single(config: AttributionConfig | None = None, **options) -> AttributionResult:
    """One decision step (`step`) across `episodes` envs: `single(checkpoint=..., step=100)`."""
    return _run_mode("single", config, options)


def case_study(config: AttributionConfig | None = None, **options) -> AttributionResult:
    """One episode, six snapshots: `case_study(checkpoint=..., seed=3, render=True)`."""
    return _run_mode("case", config, options)


def aggregate(config: AttributionConfig | None = None, **options) -> AttributionResult:
    """Means over the timesteps of many episodes: `aggregate(checkpoint=..., episodes=64)`."""
    return _run_mode("aggregate", config, options)
