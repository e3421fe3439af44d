"""Observations for attribution from environment rollouts (the only env-dependent part).

Both teams act with their checkpointed models; we keep the attributed team's observations
at the kept timesteps, its agents' alive flags, and every env's first observation (the
Stage-3 baseline: each agent's observation at the start of its episode). Timesteps after an
env's episode ended are marked invalid (the env is stepped on but not reset).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from eama.storage.checkpoint import team_model


@dataclass
class Rollout:
    obs: torch.Tensor  # [T, N, n, F] attributed team's observations at the kept timesteps
    alive: torch.Tensor  # [T, N, n] bool, alive when observed
    steps: torch.Tensor  # [T] episode step of each kept row
    valid: torch.Tensor  # [T, N] bool: the episode was still running
    start_obs: torch.Tensor  # [N, n, F] observation at episode start
    lengths: torch.Tensor  # [N] steps until the episode ended (max_steps if it did not)
    keep_every: int
    states: torch.Tensor | None = None  # [T, nstate] physics state of env `record_env` (for rendering)

    def flat(self):
        """(obs [M, n, F], baseline [M, n, F], alive [M, n], step [M], env [M]) over valid rows."""
        t, e = self.valid.nonzero(as_tuple=True)
        return self.obs[t, e], self.start_obs[e], self.alive[t, e], self.steps[t], e


def team_models(ckpt: dict) -> dict[str, nn.Module]:
    """Trained models of every team in the checkpoint (eama.storage.checkpoint.team_model), eval mode."""
    return {team: team_model(ckpt, team)[0].eval() for team in ckpt["teams"]}


@torch.no_grad()
def collect(ckpt: dict, team: str, num_envs: int, seed: int = 0, max_steps: int | None = None,
            keep_every: int = 1, deterministic: bool = True, progress: bool = False, record_env: int | None = None,
            **env_overrides) -> Rollout:
    """Run `num_envs` episodes in parallel until all ended (or `max_steps`), keeping every
    `keep_every`-th step (step 0 included) of `team`'s observations; with `record_env`, also that
    env's physics state at the kept steps (to render snapshots afterwards).
    `env_overrides` go to `make_env`: pass the checkpoint's arena (`eama.storage.checkpoint.env_overrides`)."""
    from eama.envs import make_env
    from eama.envs.episodes import play

    if keep_every < 1:
        raise ValueError(f"keep_every must be >= 1, got {keep_every}")
    env = make_env(ckpt["scenario"], num_envs=num_envs, seed=seed, **env_overrides)
    models = team_models(ckpt)
    if team not in models:
        raise KeyError(f"team {team!r} not in checkpoint; teams: {sorted(models)}")
    horizon = max_steps if max_steps is not None else env.cfg.arena.episode_steps + 1
    obs_k, alive_k, steps_k, valid_k, states_k = [], [], [], [], []
    running = torch.ones(num_envs, dtype=torch.bool)
    lengths = torch.full((num_envs,), horizon, dtype=torch.long)
    start = {}

    def keep(td, t: int) -> None:  # the observation after t steps
        obs_k.append(td[team, "observation"].clone())
        alive_k.append(td[team, "info", "alive"].squeeze(-1).clone())
        steps_k.append(t)
        valid_k.append(running.clone())
        if record_env is not None:
            states_k.append(env.sim.state_t[record_env].clone())

    def on_reset(td) -> None:
        start["obs"] = td[team, "observation"].clone()
        keep(td, 0)

    def on_step(td, t: int) -> bool:
        nonlocal running, lengths
        done = td["next", "done"].reshape(-1)
        lengths = torch.where(running & done, torch.full_like(lengths, t), lengths)
        running &= ~done
        if not running.any():
            return True
        if t % keep_every == 0 and t < horizon:
            keep(td["next"], t)
        return False

    def policy(td):
        for name, m in models.items():
            td[name, "action"] = m.act(td[name, "observation"], deterministic=deterministic)[0].clamp(-1, 1)
        return td

    try:
        # the arena's one episode loop, without resets (a finished env stays finished, its rows invalid)
        play(env, policy, max_steps=horizon, reset=False, on_reset=on_reset, on_step=on_step,
             progress="rollout" if progress else None)
    finally:
        env.close()
    start = start["obs"]
    return Rollout(torch.stack(obs_k), torch.stack(alive_k), torch.tensor(steps_k), torch.stack(valid_k),
                   start, lengths, keep_every, torch.stack(states_k) if states_k else None)


def render_states(scenario: str, states: torch.Tensor, steps, width: int = 320, height: int = 240,
                  **env_overrides) -> list:
    """Offscreen frames [H, W, 3] of recorded physics states (ring drawn at each step's radius);
    `env_overrides` as in `collect` (the arena the states came from)."""
    from eama.envs import make_env
    from eama.envs.render import ArenaRenderer

    env = make_env(scenario, num_envs=1, seed=0, **env_overrides)
    env.reset()
    renderer = ArenaRenderer(env, width=width, height=height)
    frames = []
    try:
        for state, t in zip(states, steps):
            frames.append(renderer.render_state(state, int(t)))
    finally:
        renderer.close()
        env.close()
    return frames
