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
import json
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

# The options and the samples live beside this module; importers name them from here too.
from eama.attribution.options import (  # noqa: F401
    BOOL_OPTIONS,
    INT_OPTIONS,
    MODE_DEFAULTS,
    MODES,
    UNUSED,
    AttributionConfig,
    AttributionError,
)
from eama.attribution.samples import Samples, collect_samples  # noqa: F401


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



def _load(cfg: AttributionConfig):
    """The checkpoint and the team's trained and initial MAT (CheckpointError if missing/corrupt)."""
    from eama.storage.checkpoint import load_checkpoint, mat_from_checkpoint
    ckpt = load_checkpoint(cfg.checkpoint, teams=[cfg.team])
    trained, init = mat_from_checkpoint(ckpt, cfg.team)
    return ckpt, trained, init


def _attribute(cfg: AttributionConfig, trained, init, obs, base, alive, groups, stage_names: list[str],
               times: dict, keep_obs: bool) -> tuple[dict, dict]:
    """Every stage on the rows: (arrays, diagnostics); case mode per snapshot, the others averaged."""
    from eama.attribution.runner import Aggregate, run_batches
    st = cfg.settings()
    bar = None
    if cfg.progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=obs.shape[0], desc="attribution", unit="sample")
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
        if keep_obs:  # single mode: the attributed observations (one step of N envs) beside the results
            arrays["sample_obs"] = obs.numpy()
    if bar is not None:
        bar.close()
    return arrays, diag


def _meta(cfg: AttributionConfig, ckpt: dict, smp: Samples, n_agents: int, groups, stage_names: list[str],
          seconds: dict, diag: dict) -> dict:
    from eama.attribution.layout import agent_names
    from eama.storage.checkpoint import env_overrides
    return {"config": cfg.to_dict(), "checkpoint_path": ckpt["_path"], "env_overrides": env_overrides(ckpt),
            "scenario": ckpt["scenario"], "num_ants": ckpt["num_ants"], "num_bugs": ckpt["num_bugs"],
            "agents": agent_names(cfg.team, n_agents), "samples": int(smp.obs.shape[0]),
            "subsampling": smp.description, **smp.extra,
            "quat_groups": groups, "stages": stage_names, "seconds": seconds, "diagnostics": diag,
            "index_convention": "arrays 0-based [.., h, i(query), j(key), ..]; labels w_ij 1-based as in the paper",
            "stage3_terms": "stage3_via_q[h,i,j,d,f]: to obs feature f of agent i (query, through q_i); "
                            "stage3_via_k: to obs feature f of agent j (key, through k_j)"}


def run(config: AttributionConfig, samples: Samples | tuple | None = None) -> AttributionResult:
    """Attribute per `config`, write the outputs to `config.out_dir()`, return them.

    samples: rows to attribute instead of env rollouts (Samples, or the tuple (obs, baseline,
    alive, description, extra)). Every registered stage runs (eama.attribution.runner.STAGES, in
    order; the summary and figures read the built-in ones' arrays, a new stage's arrays are saved
    beside them and its diagnostics merged into meta["diagnostics"]).
    Raises AttributionError for a missing checkpoint or an unreachable step, CheckpointError
    (eama.storage.checkpoint) for a missing/corrupt checkpoint or team, ValueError for a non-MAT team."""
    from eama.attribution.layout import quat_groups
    from eama.attribution.outputs import result_files, summary_text, write_figures
    from eama.attribution.runner import STAGES, save_npz, strict_json

    if not isinstance(config, AttributionConfig):
        raise TypeError(f"config must be an AttributionConfig, got {type(config).__name__}")
    cfg = config
    cfg.require_checkpoint()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    ckpt, trained, init = _load(cfg)
    out = cfg.out_dir()
    if out.exists() and not out.is_dir():
        raise AttributionError(f"out={str(out)!r} is a file; expected a folder (made if missing)")
    t0 = time.perf_counter()
    smp = Samples.of(samples) if samples is not None else collect_samples(cfg, ckpt)
    t_roll = time.perf_counter() - t0
    replace_result(out)
    groups = quat_groups(ckpt["num_ants"], ckpt["num_bugs"], cfg.team, trained.obs_dim)
    stage_names = list(STAGES)
    times: dict[str, float] = {}
    dtype = getattr(torch, cfg.dtype)
    trained, init = trained.to(dtype), init.to(dtype)  # float64: completeness checks below float32 rounding
    obs, base = smp.obs.to(dtype), smp.baseline.to(dtype)
    arrays, diag = _attribute(cfg, trained, init, obs, base, smp.alive, groups, stage_names, times, smp.keep_obs)
    meta = _meta(cfg, ckpt, smp, trained.n_agents, groups, stage_names, {"rollout": t_roll, **times}, diag)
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
