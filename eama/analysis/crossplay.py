"""Every final ants policy against every final bugs policy, for `python -m eama.crossplay` (eama/crossplay.py).

Policies are the final checkpoints (checkpoints/last.pt) of finished runs (summary.json); a run
shared by several study folders is played once. All runs must be of one scenario and one arena.
A run exported without its weights plays by its policies.json (eama/studies/policies.py): its pairings
that `out` holds are kept; one to be played stops the call, before anything is played, naming the runs.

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

import json
import sys
from pathlib import Path
from typing import Any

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
from eama.studies.policies import weights_digest  # noqa: F401 (re-exported)


# ------------------------------------------------------------------ finding runs
def _is_run(p: Path) -> bool:
    from eama.studies.policies import POLICIES_FILE

    return ((p / "checkpoints").is_dir() and ((p / "config.json").is_file() or (p / "checkpoints" / "last.pt").is_file())
            or (p / POLICIES_FILE).is_file())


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
            raise CrossplayError(f"{str(p)!r} holds no runs (no run folder with checkpoints/ or policies.json, no "
                                 "study.json)")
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


def _run_policies(r: Path) -> tuple[dict, dict | None]:
    """(the run's policies as eama/studies/policies.py describes them, {team: (model, arch)} or None): from
    checkpoints/last.pt, else from policies.json (a run exported without its weights). Where both are there
    they must describe one policy: weights brought back from another commit (restore_weights.sh takes each
    file as last committed) are not played under the run's name."""
    from eama.schema.config import ConfigError
    from eama.storage.checkpoint import CheckpointError, env_overrides, load_checkpoint, team_model
    from eama.studies.policies import POLICIES_FILE, PoliciesError, policies, read_policies

    try:
        card = read_policies(r) if (r / POLICIES_FILE).is_file() else None
        if not (r / "checkpoints" / "last.pt").is_file():
            if card is None:
                raise CrossplayError(f"run {str(r)!r} has neither checkpoints/last.pt nor {POLICIES_FILE} (an exported "
                                     "campaign's weights are in git history: experiments/scripts/restore_weights.sh "
                                     "<campaign folder>)")
            return card, None
        ck = load_checkpoint(r / "checkpoints" / "last.pt", teams=list(TEAMS))
        models = {team: team_model(ck, team) for team in TEAMS}
        mine = {**policies(ck, models), "arena": env_overrides(ck)}
    except (CheckpointError, ConfigError, PoliciesError) as err:  # e.g. a run made with a plugin not imported
        raise CrossplayError(f"run {str(r)!r}: {err}") from None
    if card is not None and card["teams"] != mine["teams"]:
        raise CrossplayError(f"run {str(r)!r}: its checkpoints/last.pt is not the policy its {POLICIES_FILE} describes "
                             f"(digests {[mine['teams'][t]['digest'] for t in TEAMS]} vs "
                             f"{[card['teams'][t]['digest'] for t in TEAMS]}): weights of another training (restored "
                             f"from another commit?); remove that last.pt, or export the run again from its study root")
    return mine, models


def load_policies(runs: list[Path], scenario: str | None = None) -> tuple[list[Policy], list[Policy], str, dict]:
    """(ants policies, bugs policies, scenario, arena overrides) from the runs' last checkpoints; a run exported
    without its weights gives its policies from policies.json (eama/studies/policies.py), with no model:
    its kept pairings are kept, and crossplay() stops before playing one of its pairings."""
    from eama.evaluation.play import arena_differences
    from eama.utils.cli import json_safe

    cards: dict[Path, dict] = {}
    models: dict[Path, dict] = {}
    for r in runs:
        cards[r], found = _run_policies(r)
        if found is not None:
            models[r] = found
    if scenario is not None:
        cards = {r: c for r, c in cards.items() if c["scenario"] == scenario}
        if not cards:
            raise CrossplayError(f"no run of scenario {scenario!r} among {[str(r) for r in runs]}")
    scenarios: dict[str, Path] = {}
    for r, c in cards.items():
        scenarios.setdefault(c["scenario"], r)
    if len(scenarios) > 1:
        shown = ", ".join(f"{s} (e.g. {r})" for s, r in scenarios.items())
        raise CrossplayError(f"runs of different scenarios cannot meet: {shown}; give the runs of one scenario, or "
                             "pick one with --scenario")
    scen = next(iter(scenarios))
    check_unique_names(list(cards))
    first = next((r for r in cards if r in models), next(iter(cards)))  # the arena as a checkpoint gives it
    arena = cards[first]["arena"]

    def as_json(o):  # a card's arena went through JSON (tuples are lists there): compare like with like
        return json.loads(json.dumps(json_safe(o)))

    for r, c in cards.items():  # one game: settings that only change speed (physics.nthread) may differ
        diff = arena_differences(scen, as_json(arena), as_json(c["arena"]))
        if diff:
            shown = ", ".join(f"{k}: {a!r} vs {b!r}" for k, (a, b) in diff.items())
            raise CrossplayError(f"runs trained in different arenas (scenario.env overrides): {str(first)!r} and "
                                 f"{str(r)!r} differ in {shown}; cross-play needs one arena")
    ants, bugs = [], []
    for r, c in cards.items():
        for team, bucket in (("ants", ants), ("bugs", bugs)):
            model = models[r][team][0].eval() if r in models else None
            bucket.append(Policy(team=team, run=r, run_name=r.name, config=c["teams"][team]["config"],
                                 matchup=c["matchup"], seed=c["seed"], model=model, digest=c["teams"][team]["digest"]))
    return ants, bugs, scen, arena


def check_weights(ants: list[Policy], bugs: list[Policy], todo: list[tuple[int, int]], kept: int = 0) -> None:
    """CrossplayError, before anything is played, when a pairing to play has a policy without weights."""
    missing = sorted({str(p.run) for i, j in todo for p in (ants[i], bugs[j]) if p.model is None})
    if missing:
        raise CrossplayError(f"{len(todo)} pairing(s) are to be played ({kept} kept) and {len(missing)} of their runs "
                             f"have no checkpoints/last.pt (exported without weights: policies.json only): {missing}; "
                             "run cross-play on the study root that trained them, or bring their weights back with "
                             "experiments/scripts/restore_weights.sh <campaign folder>, or give out= a crossplay.json "
                             "that holds their pairings (with fresh=false)")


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
    check_weights(ants, bugs, todo, len(everything) - len(todo))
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
