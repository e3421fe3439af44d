"""How config keys are spelled, and the one mapping of older spellings onto today's keys.

The arena's settings live in a config's `env` section nested, {section: {field: value}}; make_env
takes them flat, as keywords "section__field" (`flat_env_overrides`). `upgrade_config_dict` maps the
spellings of older versions (configs stored in config.json and checkpoints, old overrides) onto
today's keys; eama/schema/config.py applies it to every config it builds (`to_config`, `from_dict`).
"""
from __future__ import annotations

from typing import Any

LEGACY_PROFILE = "paper"  # checkpoints from before arena profiles were trained in the paper's arena
LEGACY_REVISION = 1  # configs stored before profiles had revisions ran in each profile's first
LEGACY_TRUNCATION_BOOTSTRAP = "after"  # configs stored before algo.truncation_bootstrap bootstrapped V(s_t+1)
LEGACY_VALUE_NORM_CLIP = None  # configs stored before algo.value_norm_clip did not clamp standardised values
LEGACY_VALUE_STATS = "returns"  # configs stored before algo.value_stats merged the return targets only
LEGACY_SMOOTH_CLAMP = False  # configs stored before algo.smooth_clamp clamped the ratio hard (TorchRL's)


def flat_env_overrides(env: dict) -> dict:
    """{section: {field: value}} -> make_env keywords {"section__field": value} (nested dicts, such as a
    reward's scales, go one level deeper: ants_reward__scales__center)."""
    out: dict = {}

    def walk(prefix: str, node: Any) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                walk(f"{prefix}__{k}" if prefix else str(k), v)
        else:
            out[prefix] = node

    walk("", env or {})
    return out


def _nest_env_overrides(flat: dict) -> dict:
    """make_env keywords ("arena__episode_steps" or "arena.episode_steps") -> {section: {field: value}}."""
    out: dict = {}
    for key, value in flat.items():
        *path, last = str(key).replace("__", ".").split(".")
        node = out
        for name in path:
            node = node.setdefault(name, {})
        node[last] = value
    return out

def upgrade_config_dict(d: dict, stored: bool = False) -> dict:
    """The one place where old spellings are mapped onto today's keys: configs stored by older
    versions (config.json, checkpoints' "config"; `from_dict`, `stored=True`) and old override
    spellings (`to_config` applies it to every config). Old -> new:

    - teams.<team>.stage -> teams.<team>.reward (the team's reward preset)
    - scenario.env {"arena__episode_steps": 16} -> env {"arena": {"episode_steps": 16}}
    - stored only: no `profile` (before arena profiles existed) -> LEGACY_PROFILE
    - stored only: no `arena_revision` (before profiles had revisions) -> 1, the profile's first
    - stored only: no `algo.truncation_bootstrap` (before 2026-12-24) -> "after", what those runs did
    - stored only: no `algo.value_norm_clip` (before 2026-12-24) -> null (no clamp), what those runs did
    - stored only: no `algo.value_stats` (before 2026-12-25) -> "returns", what those runs did
    - stored only: no `algo.smooth_clamp` (before 2026-12-25) -> false (a hard clamp), what those runs did
    """
    d = dict(d)
    if stored and "profile" not in d:
        d["profile"] = LEGACY_PROFILE
    if stored and "arena_revision" not in d and "scenario" in d:
        d["arena_revision"] = LEGACY_REVISION
    algo = d.get("algo")
    if stored and isinstance(algo, dict):
        legacy = {"truncation_bootstrap": LEGACY_TRUNCATION_BOOTSTRAP, "value_norm_clip": LEGACY_VALUE_NORM_CLIP,
                  "value_stats": LEGACY_VALUE_STATS, "smooth_clamp": LEGACY_SMOOTH_CLAMP}
        d["algo"] = {**{k: v for k, v in legacy.items() if k not in algo}, **algo}
    scenario = d.get("scenario")
    if isinstance(scenario, dict) and "env" in scenario:
        scenario = dict(scenario)
        old = scenario.pop("env") or {}
        d["scenario"] = scenario
        if old:
            env = _nest_env_overrides(flat_env_overrides(d.get("env") or {}) | dict(old))
            d["env"] = env
    teams = d.get("teams")
    if isinstance(teams, dict):
        teams = {t: dict(tc) if isinstance(tc, dict) else tc for t, tc in teams.items()}
        for tc in teams.values():
            if isinstance(tc, dict) and "stage" in tc:
                stage = tc.pop("stage")
                tc.setdefault("reward", stage)
        d["teams"] = teams
    return d
