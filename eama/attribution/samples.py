"""The rows an attribution run attributes (Samples), drawn from env rollouts in the checkpoint's
arena per mode: one decision step across many envs (single), snapshots of one episode (case), or
the timesteps of many episodes (aggregate)."""
from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np
import torch

from eama.attribution.options import AttributionConfig, AttributionError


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


def collect_samples(config: AttributionConfig, ckpt: dict) -> Samples:
    """The rows of the config's mode, from env rollouts in the checkpoint's arena."""
    from eama.storage.checkpoint import env_overrides
    env = env_overrides(ckpt)  # the arena the checkpoint was trained in
    draw = {"single": _single_step, "case": _case_study, "aggregate": _aggregate}[config.mode]
    return draw(config, ckpt, env)


def _single_step(cfg: AttributionConfig, ckpt: dict, env: dict) -> Samples:
    """Decision step `cfg.step` of every env whose episode is still running then."""
    from eama.attribution.rollout import collect
    t = cfg.step
    ro = collect(ckpt, cfg.team, cfg.episodes, seed=cfg.seed, max_steps=t + 1, keep_every=max(t, 1),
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


def _case_study(cfg: AttributionConfig, ckpt: dict, env: dict) -> Samples:
    """Six snapshots uniformly over env `cfg.case_env`'s episode after its first step, rendered if asked
    (else schematics)."""
    from eama.attribution.rollout import collect
    from eama.envs.render import strip_indices
    e = cfg.case_env
    ro = collect(ckpt, cfg.team, max(e + 1, 1), seed=cfg.seed, max_steps=cfg.max_steps or None, keep_every=1,
                 deterministic=cfg.deterministic, progress=cfg.progress, record_env=e, **env)
    length = int(ro.lengths[e])
    # from step 1 on: the observation at step 0 is Stage 3's baseline, so its attribution would be 0 by construction
    snaps = [1 + s for s in strip_indices(length - 1, min(6, length - 1))] if length > 1 else [0]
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


def _aggregate(cfg: AttributionConfig, ckpt: dict, env: dict) -> Samples:
    """Every `keep_every`-th timestep of `episodes` episodes, at most `max_samples` rows drawn at random."""
    from eama.attribution.rollout import collect
    rng = np.random.default_rng(cfg.seed)
    ro = collect(ckpt, cfg.team, cfg.episodes, seed=cfg.seed, max_steps=cfg.max_steps or None,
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
