"""Playing cross-play pairings, for eama/analysis/crossplay.py: the policies, a batch's joint policy (each
policy acts once per step on all the worlds where it plays) and the batches of pairings, with each
pairing's record (wins, draws, losses, Wilson 95% interval, formation metrics)."""
from __future__ import annotations

import hashlib
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch


class CrossplayError(ValueError):
    """Bad input to cross-play: no runs, mixed scenarios or arenas, an unreadable checkpoint."""


@dataclass
class Policy:
    team: str
    run: Path
    run_name: str  # <matchup>-s<seed>
    config: str  # this team's arch-training, e.g. "mat-cur"
    matchup: str
    seed: int
    model: torch.nn.Module | None = field(repr=False)  # None: a run exported without weights (policies.json)
    digest: str = ""  # of the team's weights: the same policy in a pool and in its export has one digest

    @property
    def label(self) -> str:
        return self.run_name


class Router:
    """The joint policy of a batch of pairings: world w plays ants `ants_of[w]` against bugs `bugs_of[w]`;
    each policy acts once per step on all its worlds."""

    def __init__(self, ants: list[Policy], bugs: list[Policy], ants_of: np.ndarray, bugs_of: np.ndarray,
                 deterministic: bool = True) -> None:
        self.groups = {"ants": [(p.model, torch.as_tensor(np.flatnonzero(ants_of == i))) for i, p in enumerate(ants)],
                       "bugs": [(p.model, torch.as_tensor(np.flatnonzero(bugs_of == j))) for j, p in enumerate(bugs)]}
        self.groups = {t: [(m, w) for m, w in g if len(w)] for t, g in self.groups.items()}
        self.deterministic = deterministic

    @torch.no_grad()
    def __call__(self, td):
        for team, groups in self.groups.items():
            obs = td[team, "observation"]
            action = None
            for model, worlds in groups:
                a = model.act(obs[worlds], deterministic=self.deterministic)[0]
                if action is None:
                    action = torch.zeros(*obs.shape[:-1], a.shape[-1], dtype=a.dtype)
                action[worlds] = a
            td[team, "action"] = action
        return td


def envs_per_pairing_for(episodes: int, wanted: int) -> int:
    """The largest divisor of `episodes` not above `wanted`: every world then plays the same number of
    episodes, and each pairing exactly `episodes`."""
    return max(d for d in range(1, max(1, min(wanted, episodes)) + 1) if episodes % d == 0)


def _batch_seed(seed: int, keys: list[tuple[str, ...]]) -> int:
    h = hashlib.sha256(f"{seed}|{keys!r}".encode()).hexdigest()
    return int(h[:8], 16)


def _pairing_key(ants_run: str, ants_digest: str, bugs_run: str, bugs_digest: str) -> tuple[str, str, str, str]:
    return ants_run, ants_digest, bugs_run, bugs_digest


def _record(ants: list[Policy], bugs: list[Policy], i: int, j: int, rs: list[tuple[dict, dict | None]],
            formation: bool) -> dict[str, Any]:
    """One pairing's record from its episodes' results (and formation counts)."""
    from eama.utils.stats import wilson_interval

    n = len(rs)
    w = sum(r["outcome"] == 1 for r, _ in rs)
    d = sum(r["outcome"] == 3 for r, _ in rs)
    lo, hi = wilson_interval(w, n)
    rec = {"ants_run": ants[i].run_name, "bugs_run": bugs[j].run_name, "ants_digest": ants[i].digest,
           "bugs_digest": bugs[j].digest, "ants_config": ants[i].config,
           "bugs_config": bugs[j].config, "co_trained": ants[i].run == bugs[j].run, "episodes": n, "wins": w,
           "draws": d, "losses": n - w - d, "ants_win_rate": w / n if n else float("nan"),
           "ants_win_ci95": [lo, hi], "mean_length": sum(r["length"] for r, _ in rs) / max(n, 1)}
    if formation:
        from eama.evaluation.formation import METRICS

        for k in (*METRICS, "joint_pushes"):
            vals = [f[k] for _, f in rs if f is not None and not math.isnan(f[k])]
            rec[f"formation/{k}"] = sum(vals) / len(vals) if vals else float("nan")
    return rec


def play_batch(ants: list[Policy], bugs: list[Policy], chunk: list[tuple[int, int]], scenario: str, arena: dict,
               episodes: int, worlds: int, seed: int, deterministic: bool, formation: bool,
               label: str | None = None) -> list[dict[str, Any]]:
    """The records of one batch of pairings: `worlds` worlds per pairing in one env, `episodes` each. The
    batch's seed comes from its pairings (policies and digests), so pairings played in separate calls never
    share spawn states or action noise."""
    from eama.envs import make_env
    from eama.evaluation.play import play_episodes

    ants_of = np.repeat([i for i, _ in chunk], worlds)
    bugs_of = np.repeat([j for _, j in chunk], worlds)
    batch_seed = _batch_seed(seed, [(ants[i].run_name, ants[i].digest, bugs[j].run_name, bugs[j].digest)
                                    for i, j in chunk])
    torch.manual_seed(batch_seed)  # the sampled actions' noise
    env = make_env(scenario, num_envs=len(chunk) * worlds, seed=batch_seed, **arena)
    recorder = None
    if formation:
        from eama.evaluation.formation import FormationRecorder

        recorder = FormationRecorder(env)
    try:
        s = play_episodes(recorder or env, Router(ants, bugs, ants_of, bugs_of, deterministic),
                          len(chunk) * episodes, progress=label)
    finally:
        env.close()
    per: list[list[tuple[dict, dict | None]]] = [[] for _ in chunk]
    form = recorder.counted(s["results"]) if recorder is not None else [None] * len(s["results"])
    for r, f in zip(s["results"], form):
        per[r["env"] // worlds].append((r, f))
    return [_record(ants, bugs, i, j, rs, formation) for (i, j), rs in zip(chunk, per)]


def play_pairings(ants: list[Policy], bugs: list[Policy], scenario: str, arena: dict, episodes: int = 32,
                  envs_per_pairing: int = 8, max_worlds: int = 2048, seed: int = 0, deterministic: bool = True,
                  formation: bool = False, progress: bool = True,
                  pairings: list[tuple[int, int]] | None = None, on_batch=None) -> list[dict[str, Any]]:
    """Every ants policy against every bugs policy (or the given (ants index, bugs index) pairings); one
    record per pairing, in the order of the pairings. `on_batch(pairings, records)` after each batch
    (play_batch plays one)."""
    if episodes < 1 or envs_per_pairing < 1 or max_worlds < 1:
        raise CrossplayError(f"episodes, envs_per_pairing and max_worlds must be >= 1, got {episodes}, "
                             f"{envs_per_pairing}, {max_worlds}")
    E = envs_per_pairing_for(episodes, envs_per_pairing)
    if pairings is None:
        pairings = [(i, j) for i in range(len(ants)) for j in range(len(bugs))]
    if not pairings:
        return []
    per_batch = max(1, max_worlds // E)
    chunks = [pairings[k:k + per_batch] for k in range(0, len(pairings), per_batch)]
    records: list[dict[str, Any]] = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(pairings), desc="cross-play pairings", unit="pairing", file=sys.stderr)
    for c, chunk in enumerate(chunks):
        batch = play_batch(ants, bugs, chunk, scenario, arena, episodes, E, seed, deterministic, formation,
                           label=f"batch {c + 1}/{len(chunks)}" if progress else None)
        records += batch
        if on_batch is not None:
            on_batch(chunk, batch)
        if bar is not None:
            bar.update(len(chunk))
    if bar is not None:
        bar.close()
    return records


__all__ = ["CrossplayError", "Policy", "Router", "envs_per_pairing_for", "play_batch", "play_pairings"]
