"""Every final ants policy against every final bugs policy, for `python -m eama.crossplay` (eama/crossplay.py).

Policies are the final checkpoints (checkpoints/last.pt) of finished runs (summary.json); a run
shared by several study folders is played once. All runs must be of one scenario and one arena.

Incremental: a pairing already in `out`'s crossplay.json, played with the same settings (the game
as resolved, episodes, worlds per pairing, seed, actions, formation, CROSSPLAY_VERSION) by the same
two policies (run names and a digest of each team's model and weights), is kept and not played
again, so a growing campaign plays only its new pairings (`fresh=true` plays every pairing);
crossplay.json is rewritten after each batch, so a killed call keeps the batches it finished.

Batched by policy, not by pairing: the pairings are packed into a few large SumoEnv batches
(`envs_per_pairing` worlds per pairing, at most `max_worlds` worlds per batch), and at every step
each ants policy acts once on all the worlds where it plays (one forward per policy and step, not
per pairing); episodes are counted by `eama.evaluation.play.play_episodes`, so each pairing gets exactly
`episodes` episodes. What it writes: eama/crossplay.py
(the command).
"""
from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import torch

from eama.analysis.crossplay_outputs import (  # noqa: F401
    action_mode,
    plot_matrix,
    plot_ratings,
    rate,
    ratings_table,
    robustness,
    write_document,
    write_outputs,
)
from eama.analysis.crossplay_play import (  # noqa: F401 (re-exported)
    CrossplayError,
    Policy,
    Router,
    _pairing_key,
    envs_per_pairing_for,
    play_batch,
    play_pairings,
)
from eama.envs.settings import TEAMS


# ------------------------------------------------------------------ finding runs
def _is_run(p: Path) -> bool:
    return (p / "checkpoints").is_dir() and ((p / "config.json").is_file() or (p / "checkpoints" / "last.pt").is_file())


def collect_runs(paths: list[str | Path], log=None) -> list[Path]:
    """Run folders named by `paths` (run folders, study folders, or folders holding either), deduplicated
    by their real path, finished ones only (an unfinished run is reported and left out)."""
    from eama.studies.sweep import STUDY_FILE, find_study_folders, is_finished, study_runs

    log = log or (lambda msg: print(msg, file=sys.stderr))
    found: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if not p.exists():
            raise CrossplayError(f"{str(p)!r} does not exist")
        if _is_run(p):
            runs = [p]
        elif (p / STUDY_FILE).is_file() or any(p.glob(f"*/{STUDY_FILE}")) or any(p.glob(f"*/*/{STUDY_FILE}")):
            runs = [r for f in find_study_folders([p]) for rs in study_runs(f).values() for r in rs]
        else:
            runs = sorted(c for c in p.iterdir() if c.is_dir() and _is_run(c))
        if not runs:
            raise CrossplayError(f"{str(p)!r} holds no runs (no run folder with checkpoints/, no study.json)")
        for r in runs:
            if r.resolve() not in [f.resolve() for f in found]:
                found.append(r)
    finished = [r for r in found if is_finished(r)]
    for r in found:
        if r not in finished:
            log(f"eama.crossplay: {r} is not finished (no summary.json); left out")
    if not finished:
        raise CrossplayError(f"none of the runs under {[str(p) for p in paths]} is finished (summary.json)")
    return sorted(finished, key=lambda r: (r.name, str(r)))


def check_unique_names(runs: list[Path]) -> None:
    """Policies are keyed by run name in the matrix, the ratings and the tables: two different runs of the
    runs that play (one scenario: each scenario's pool names its runs alike) may not share one."""
    by_name: dict[str, Path] = {}
    for r in runs:
        if r.name in by_name:
            raise CrossplayError(f"two different runs are named {r.name!r}: {str(by_name[r.name])!r} and {str(r)!r}; "
                                 "give the runs of one pool (or the pool and its export, not both); to play runs of two "
                                 "campaigns against each other, link one under a name of its own (ln -s <run> <folder>/4x-<name>)")
        by_name[r.name] = r


def load_policies(runs: list[Path], scenario: str | None = None) -> tuple[list[Policy], list[Policy], str, dict]:
    """(ants policies, bugs policies, scenario, arena overrides) from the runs' last checkpoints."""
    from eama.evaluation.play import arena_differences
    from eama.schema.config import ConfigError, from_dict
    from eama.storage.checkpoint import CheckpointError, env_overrides, load_checkpoint, team_model
    from eama.studies.sweep import matchup_name, team_training

    cks = {}
    for r in runs:
        if not (r / "checkpoints" / "last.pt").is_file():  # the policies' digests need them, played or kept
            raise CrossplayError(f"run {str(r)!r} has no checkpoints/last.pt (an exported campaign's weights are in "
                                 "git history: experiments/scripts/restore_weights.sh <campaign folder>)")
        try:
            cks[r] = load_checkpoint(r / "checkpoints" / "last.pt", teams=list(TEAMS))
        except CheckpointError as err:
            raise CrossplayError(f"run {str(r)!r}: {err}") from None
    if scenario is not None:
        cks = {r: ck for r, ck in cks.items() if ck["scenario"] == scenario}
        if not cks:
            raise CrossplayError(f"no run of scenario {scenario!r} among {[str(r) for r in runs]}")
    scenarios: dict[str, Path] = {}
    for r, ck in cks.items():
        scenarios.setdefault(ck["scenario"], r)
    if len(scenarios) > 1:
        shown = ", ".join(f"{s} (e.g. {r})" for s, r in scenarios.items())
        raise CrossplayError(f"runs of different scenarios cannot meet: {shown}; give the runs of one scenario, or "
                             "pick one with --scenario")
    scen = next(iter(scenarios))
    check_unique_names(list(cks))
    first = next(iter(cks))
    arena = env_overrides(cks[first])
    for r, ck in cks.items():  # one game: settings that only change speed (physics.nthread) may differ
        diff = arena_differences(scen, arena, env_overrides(ck))
        if diff:
            shown = ", ".join(f"{k}: {a!r} vs {b!r}" for k, (a, b) in diff.items())
            raise CrossplayError(f"runs trained in different arenas (scenario.env overrides): {str(first)!r} and "
                                 f"{str(r)!r} differ in {shown}; cross-play needs one arena")
    ants, bugs = [], []
    for r, ck in cks.items():
        try:  # e.g. a run made with a plugin this process has not imported: one line naming it
            cfg = from_dict(ck["config"], f"checkpoint {str(r / 'checkpoints' / 'last.pt')!r}")
            models = {team: team_model(ck, team) for team in TEAMS}
        except (ConfigError, CheckpointError) as err:
            raise CrossplayError(str(err)) from None
        for team, bucket in (("ants", ants), ("bugs", bugs)):
            model, arch = models[team]
            bucket.append(Policy(team=team, run=r, run_name=r.name, config=f"{arch}-{team_training(cfg, team)}",
                                 matchup=matchup_name(cfg), seed=cfg.seed, model=model.eval(),
                                 digest=weights_digest(model, _model_spec(ck["teams"][team]))))
    return ants, bugs, scen, arena


def _model_spec(entry: dict) -> str:
    """A checkpoint team entry's architecture and constructor settings (not the initialisation-only ones)."""
    from eama.storage.checkpoint import INIT_ONLY_KWARGS
    from eama.utils.cli import json_safe

    kwargs = {k: v for k, v in dict(entry.get("model_kwargs") or {}).items() if k not in INIT_ONLY_KWARGS}
    return f"{entry['arch']}|{json.dumps(json_safe(kwargs), sort_keys=True)}"


def weights_digest(model: torch.nn.Module, spec: str = "") -> str:
    """sha256 (16 hex digits) of a model's `spec` (its architecture and constructor settings: a head
    count changes no shape) and its state_dict: names, dtypes, shapes and bytes."""
    h = hashlib.sha256(spec.encode())
    for name, t in sorted(model.state_dict().items()):
        t = t.detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()[:16]


# ------------------------------------------------------------------ incremental
CROSSPLAY_VERSION = 2  # of how a pairing is played and recorded: records of another version are played again


def play_settings(scenario: str, arena: dict, episodes: int, envs_per_pairing: int, seed: int,
                  deterministic: bool, formation: bool) -> dict[str, Any]:
    """What decides a pairing's episodes: the game as this code resolves it (the whole EnvConfig, not
    only the overrides, so a changed default is another game; physics.nthread only changes speed)
    and how it is played. Not max_worlds: it packs pairings into batches, and a batch's worlds are seeded
    from `seed` and the pairings it holds, so another packing (or an incremental run playing a pairing
    with others) draws other episodes of the same game: the same distribution, not the same samples."""
    from eama.evaluation.play import resolved_game
    from eama.utils.cli import json_safe

    return json.loads(json.dumps(json_safe({
        "version": CROSSPLAY_VERSION, "scenario": scenario, "game": resolved_game(scenario, arena), "episodes": episodes,
        "envs_per_pairing": envs_per_pairing_for(episodes, envs_per_pairing), "seed": seed,
        "actions": "deterministic" if deterministic else "sampled", "formation": formation})))


def _differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b)) for d in _differences(a.get(k), b.get(k), f"{prefix}{k}.")]
    return [] if a == b else [prefix.rstrip(".")]


def kept_pairings(out: Path, settings: dict[str, Any], log=None) -> dict[tuple[str, str, str, str], dict[str, Any]]:
    """The records of `out`/crossplay.json played with `settings`, by (ants run, digest, bugs run, digest);
    none when the file is missing, unreadable or played otherwise (said, with the settings that differ)."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    path = Path(out) / "crossplay.json"
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as err:
        log(f"eama.crossplay: {path} is unreadable ({err}); every pairing is played")
        return {}
    if not isinstance(doc, dict) or doc.get("settings") != settings:
        old = doc.get("settings") if isinstance(doc, dict) else None
        shown = ", ".join(_differences(old, settings)[:6]) if isinstance(old, dict) else "none recorded"
        log(f"eama.crossplay: {path} was played with other settings ({shown}); every pairing is played")
        return {}
    kept = {}
    for r in doc.get("pairings", []):
        if isinstance(r, dict) and r.get("ants_digest") and r.get("bugs_digest"):
            kept[_pairing_key(r["ants_run"], r["ants_digest"], r["bugs_run"], r["bugs_digest"])] = r
    return kept


def crossplay(paths: list[str | Path], out: str | Path = "reports/crossplay", episodes: int = 32,
              envs_per_pairing: int = 8, max_worlds: int = 2048, seed: int = 0, sampled: bool = False,
              scenario: str | None = None, formation: bool = False, n_boot: int = 200, progress: bool = True,
              fresh: bool = False, log=None) -> dict[str, Any]:
    """Cross-play of the runs under `paths` into `out`, playing only the pairings `out` does not hold
    yet (unless `fresh`); crossplay.json is rewritten after every batch, so a killed call loses only
    the batch it was in. `out` then describes exactly the runs given: pairings of other runs it held
    are dropped."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    runs = collect_runs(paths, log)
    ants, bugs, scen, arena = load_policies(runs, scenario)
    settings = play_settings(scen, arena, episodes, envs_per_pairing, seed, not sampled, formation)
    kept = {} if fresh else kept_pairings(Path(out), settings, log)
    everything = [(i, j) for i in range(len(ants)) for j in range(len(bugs))]
    done: dict[tuple[int, int], dict[str, Any]] = {}
    for i, j in everything:
        r = kept.get(_pairing_key(ants[i].run_name, ants[i].digest, bugs[j].run_name, bugs[j].digest))
        if r is not None:  # its labels as this code gives them
            done[i, j] = {**r, "ants_config": ants[i].config, "bugs_config": bugs[j].config,
                          "co_trained": ants[i].run == bugs[j].run}
    todo = [ij for ij in everything if ij not in done]
    if len(kept) > len(done):
        log(f"eama.crossplay: {len(kept) - len(done)} pairing(s) in {Path(out) / 'crossplay.json'} are of policies not "
            "given now (other runs, or runs trained again): dropped, as out= describes exactly the runs given")
    if done:
        log(f"eama.crossplay: {len(done)} of {len(everything)} pairings kept from {Path(out) / 'crossplay.json'} "
            "(same policies and settings; fresh=true plays them again)")

    def save(chunk: list[tuple[int, int]], records: list[dict[str, Any]]) -> None:
        done.update(zip(chunk, records))
        write_document(Path(out), scen, not sampled, settings, [done[ij] for ij in everything if ij in done],
                       complete=False)

    play_pairings(ants, bugs, scen, arena, episodes, envs_per_pairing, max_worlds, seed, deterministic=not sampled,
                  formation=formation, progress=progress, pairings=todo, on_batch=save)
    records = [done[ij] for ij in everything]
    files = write_outputs(records, ants, bugs, scen, Path(out), deterministic=not sampled, n_boot=n_boot, seed=seed,
                          settings=settings)
    return {"scenario": scen, "records": records, "files": {k: str(v) for k, v in files.items()},
            "ants": [p.run_name for p in ants], "bugs": [p.run_name for p in bugs], "played": len(todo),
            "kept": len(everything) - len(todo)}
