"""Deterministic episodes between team checkpoints, for `python -m eama.evaluate` (eama/evaluate.py):
each team's policy from its checkpoint, the arena both were trained in (checkpoints from different
arenas refused unless `arena=` picks one), the policies' means as actions, random (seeded) resets,
win rates with Wilson intervals, and the episode video / snapshot strip through eama.envs.render.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import TensorDictSequential
from torchrl.envs.utils import ExplorationType, set_exploration_type

from eama.envs.episodes import play
from eama.envs.settings import ARENA_IGNORED, TEAMS
from eama.utils.cli import json_safe
from eama.utils.stats import wilson_interval

OUTCOMES = {1: "ants_win", 2: "bugs_win", 3: "draw"}


def play_episodes(env, policy, episodes: int, max_steps: int | None = None, progress: str | None = None
                  ) -> dict[str, Any]:
    """Play until `episodes` episodes are counted, actions deterministic; per-episode outcome, length,
    mean per-agent returns, ranks, summarised (win/draw rates with CIs, means).

    The episodes are played and counted by the arena's one episode loop, `eama.envs.episodes.play`
    (which episodes count never depends on how long they last or how they end; episodes cut short by
    a physics reset are skipped, "physics_resets_skipped", and replayed). Results carry "env" and
    "episode" (index among that env's counted episodes). `progress`: a progress bar label.
    """
    played = play(env, policy, episodes, max_steps=max_steps, exploration=ExplorationType.DETERMINISTIC,
                  progress=progress)
    out = summarize(played.results)
    out["physics_resets_skipped"] = played.physics_resets_skipped
    return out


NOT_AVERAGED = ("outcome", "env", "episode")


def evaluation_metrics(env, policy, episodes: int, formation: bool = False, progress: str | None = None) -> dict[str, Any]:
    """A training run's eval/* metrics: `episodes` deterministic episodes of `policy` in `env` (its
    rates, lengths and returns; with `formation`, the formation metrics of the same episodes)."""
    recorder = None
    if formation:  # eama/evaluation/formation.py
        from eama.evaluation.formation import FormationRecorder

        recorder = FormationRecorder(env)
    s = play_episodes(recorder or env, policy, episodes, progress=progress)
    out = {"eval/episodes": s["episodes"]}
    for k in ("ants_win_rate", "bugs_win_rate", "draw_rate", "mean_length", "mean_ants_return", "mean_bugs_return"):
        if k in s and math.isfinite(s[k]):  # no rates over 0 counted episodes
            out[f"eval/{k.replace('mean_', '')}"] = s[k]
    out["eval/physics_resets_skipped"] = s["physics_resets_skipped"]
    out["eval/ants_win_ci95"] = json_safe(s.get("ants_win_ci95"))
    if recorder is not None:
        out.update(recorder.summary(s["results"]))
    return out


def summarize(results: list[dict]) -> dict[str, Any]:
    n = len(results)
    out: dict[str, Any] = {"episodes": n}
    for code, name in OUTCOMES.items():
        k = sum(r["outcome"] == code for r in results)
        lo, hi = wilson_interval(k, n)
        out[f"{name}_rate"] = k / n if n else float("nan")
        out[f"{name}_ci95"] = [lo, hi]
    if n:
        for key in results[0]:
            if key not in NOT_AVERAGED:
                out[f"mean_{key}"] = sum(r[key] for r in results) / n
    out["results"] = results
    return out


def arena_differences(scenario: str, a: dict, b: dict) -> dict[str, tuple]:
    """{override key: (a's value, b's value)} of two `make_env` override sets that make different
    arenas; {} when they resolve to the same EnvConfig (e.g. one spells out a default). Generic over
    the keys, so any EnvConfig field (a profile included) is compared."""


    raw = {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)
           and k.replace("__", ".") not in ARENA_IGNORED}
    if not raw:
        return {}
    try:
        ra, rb = (resolved_game(scenario, o) for o in (a, b))
    except (ValueError, TypeError, AttributeError, KeyError):  # a key this version does not know: compare as given
        return raw
    return raw if ra != rb else {}


def resolved_game(scenario: str, overrides: dict) -> dict[str, Any]:
    """The whole EnvConfig that `make_env` overrides give, as a dict, without the ARENA_IGNORED
    settings: two override sets make one game exactly when these are equal."""
    import dataclasses

    from eama.envs import EnvConfig

    game = dataclasses.asdict(EnvConfig.from_overrides(scenario, **overrides))
    for key in ARENA_IGNORED:
        *path, last = key.split(".")
        node = game
        for part in path:
            node = node.get(part, {})
        node.pop(last, None)
    return game


def resolve_arena(ck: dict[str, dict], arena: str | None = None) -> tuple[dict, str]:
    """(make_env overrides, which arena) for a match between ck["ants"] and ck["bugs"].

    arena=None: the arena both were trained in (CheckpointError if they differ); "ants" / "bugs":
    that team's training arena."""
    from eama.storage.checkpoint import CheckpointError
    from eama.storage.checkpoint import env_overrides as checkpoint_env_overrides

    ov = {t: checkpoint_env_overrides(ck[t]) for t in TEAMS}
    if arena in TEAMS:
        return ov[arena], arena
    if arena not in (None, ""):
        raise ValueError(f"arena={arena!r} unknown; expected 'ants' or 'bugs' (whose training arena to play in)")
    diff = arena_differences(ck["ants"]["scenario"], ov["ants"], ov["bugs"])
    if diff:
        show = lambda v: "default" if v is None else repr(v)  # noqa: E731 - None: not overridden
        shown = ", ".join(f"{k}: ants {show(va)} vs bugs {show(vb)}" for k, (va, vb) in diff.items())
        raise CheckpointError(f"the ants and bugs checkpoints were trained in different arenas ({shown}); "
                              "pass arena=ants or arena=bugs to play in one of them")
    return ov["ants"], "both"


def load_team_actor(ckpt: dict, team: str):
    from eama.models.policy import team_modules
    from eama.storage.checkpoint import team_model

    model, arch = team_model(ckpt, team)
    return team_modules(model.eval(), team)[0], arch


def evaluate_checkpoints(ants: str, bugs: str, episodes: int = 32, num_envs: int = 16, seed: int = 0,
                         reward: str = "composite", video: bool = True, out: str | None = None,
                         env_overrides: dict | None = None, arena: str | None = None,
                         profile: str | None = None, progress: bool = False) -> dict[str, Any]:
    """Deterministic episodes between two team checkpoints. The arena: `env_overrides` if given, else
    the one both were trained in (`arena="ants"|"bugs"` picks one when they differ; see resolve_arena).
    The summary says which ("arena": {"from": "both"|"ants"|"bugs"|"given", "env_overrides": ...}).
    `profile`, if given, must be the arena profile both checkpoints were trained in. The video goes to
    `out`, else outputs/evaluate/<ants run>_vs_<bugs run>-s<seed> (never into a run's checkpoints/)."""
    from eama.envs import make_env
    from eama.storage.checkpoint import CheckpointError, check_profile, load_checkpoint

    if episodes < 1 or num_envs < 1:
        raise ValueError(f"episodes and num_envs must be >= 1, got {episodes}, {num_envs}")
    if arena not in (None, "", *TEAMS):
        raise ValueError(f"arena={arena!r} unknown; expected 'ants' or 'bugs' (whose training arena to play in)")
    ck = {"ants": load_checkpoint(ants, teams=["ants"]), "bugs": load_checkpoint(bugs, teams=["bugs"])}
    if ck["ants"]["scenario"] != ck["bugs"]["scenario"]:
        raise CheckpointError(f"the ants checkpoint is for {ck['ants']['scenario']!r} but the bugs one for "
                              f"{ck['bugs']['scenario']!r}; both teams must come from the same scenario")
    scenario = ck["ants"]["scenario"]
    for t in TEAMS:
        check_profile(ck[t], profile)
    if env_overrides is None:  # the training arena (e.g. shorter smoke episodes)
        env_overrides, source = resolve_arena(ck, arena)
    else:
        source = "given"
    torch.manual_seed(seed)
    actors, archs = {}, {}
    for t in TEAMS:
        actors[t], archs[t] = load_team_actor(ck[t], t)
    policy = TensorDictSequential(actors["ants"], actors["bugs"])
    env = make_env(scenario, num_envs=num_envs, seed=seed, ants_reward=reward, bugs_reward=reward, **env_overrides)
    try:
        summary = play_episodes(env, policy, episodes, progress="evaluate" if progress else None)
    finally:
        env.close()
    summary.update({"scenario": scenario, "ants_checkpoint": ck["ants"]["_path"], "bugs_checkpoint": ck["bugs"]["_path"],
                    "ants_arch": archs["ants"], "bugs_arch": archs["bugs"], "reward": reward,
                    "arena": {"from": source, "env_overrides": dict(env_overrides)}})
    if video:
        if not out:
            from eama.storage.checkpoint import run_label

            out = f"outputs/evaluate/{run_label(ck['ants']['_path'])}_vs_{run_label(ck['bugs']['_path'])}-s{seed}"
        summary["video"] = render_episode(scenario, policy, out, seed, env_overrides)
    return summary


def render_episode(scenario: str, policy, out_dir: str, seed: int = 0, env_overrides: dict | None = None,
                   every: int = 4, fps: int = 15) -> dict | None:
    """Video + snapshot strip of one deterministic episode (eama.envs.render); None if unavailable.

    Returns {"video": path, "strip": path}. Rendering needs an offscreen GL (MUJOCO_GL=egl); a
    failure is reported on stderr and never loses a training run.
    """
    try:
        from eama.envs import make_env
        from eama.envs import render as render_mod
    except ImportError as err:
        print(f"eama.evaluate: eama.envs.render not available ({err}); no video written", file=sys.stderr)
        return None
    try:
        from eama.evaluation.formation import FormationRecorder  # formation metrics drawn under the strip

        env = make_env(scenario, num_envs=1, seed=seed, **(env_overrides or {}))
        recorder = FormationRecorder(env, keep_series=True)
        try:
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                ep = render_mod.render_episode(recorder, policy, every=every, progress=False)
        finally:
            env.close()
        # A short episode (smoke runs) gets as many strip panels as it has frames, up to 6.
        paths = render_mod.write_outputs(ep, Path(out_dir) / "episode", fps=fps, strip_frames=min(6, len(ep.frames)),
                                         series=recorder.series())
        return {k: str(v) for k, v in paths.items()}
    except Exception as err:  # noqa: BLE001 - rendering is optional output
        print(f"eama.evaluate: rendering failed ({type(err).__name__}: {err}); no video written", file=sys.stderr)
        return None


def format_summary(summary: dict) -> str:
    n = summary["episodes"]
    lines = [f"{summary['scenario']}: {summary['ants_arch']} ants vs {summary['bugs_arch']} bugs, {n} deterministic episodes"]
    arena = summary.get("arena")
    if arena:
        where = {"both": "the arena both teams were trained in", "given": "the given arena"}.get(
            arena["from"], f"the {arena['from']}' training arena")
        lines.append(f"  arena: {where} ({arena['env_overrides'] or 'defaults'})")
    if n == 0:
        lines.append("  no episode counted: every one was cut short by a physics reset (rates are null in JSON)")
    for name in OUTCOMES.values() if n else ():
        lo, hi = summary[f"{name}_ci95"]
        lines.append(f"  {name:9s} {summary[name + '_rate']:.3f}  (95% CI {lo:.3f}-{hi:.3f})")
    if summary.get("physics_resets_skipped"):
        lines.append(f"  {summary['physics_resets_skipped']} episode(s) cut short by a physics reset skipped (replaced)")
    if n:
        unit = f" (reward={summary['reward']}: a training's eval/*_return sums its phase's reward)" if summary.get("reward") else ""
        lines.append(f"  mean length {summary['mean_length']:.1f}, ants return {summary['mean_ants_return']:.2f}, "
                     f"bugs return {summary['mean_bugs_return']:.2f}{unit}")
    if summary.get("video"):
        lines.append(f"  video: {summary['video'].get('video')}  strip: {summary['video'].get('strip')}")
    return "\n".join(lines)
