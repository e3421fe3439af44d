"""The one loop that plays arena episodes to their end, for every tool that needs whole episodes
(evaluation, cross-play, training's stage-end evaluation, describe's balance contests, render,
attribution rollouts).

    played = play(env, policy, episodes=32)          # policy: any callable TensorDict -> TensorDict
    played.results  # [{"outcome", "length", "<team>_return", "<team>_rank", "env", "episode"}, ...]

Which episodes count never depends on how long they last or how they end: world i of the B
worlds counts only its own first episodes, ceil(episodes / B) at most, taken round by round
(every world's k-th episode before any world's (k+1)-th; the last round truncated in world order).
Keeping the first `episodes` done events instead would let a quick second episode in one world
displace a long first one in another, under-counting long games (draws last to T). An episode
cut short by a physics reset (root "physics_reset", or no outcome) is no game result: it is
skipped (`physics_resets_skipped`) and, with `reset=True`, that world plays one more.

`reset=True` (default) steps with `env.step_and_maybe_reset`, so finished worlds respawn;
`reset=False` steps with `env.step` only: every world plays one episode (a finished world stays
finished, see eama.envs.arena) and the loop ends when all have finished.

Per-step recording goes through callbacks (frames, formation metrics, attribution samples):
`on_reset(td)` once after the reset with the first observations, and `on_step(td, k)` after each
step, k = steps played (1-based), td = the stepped tensordict (observation and actions at the
step, its result under "next"); with `reset=False` the env is still in the state of td["next"]
(with `reset=True` finished worlds are already respawned). `on_step` returning True stops the loop.
An env wrapper with `step`/`step_and_maybe_reset` (eama.evaluation.formation.FormationRecorder) works too.
"""
from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

Policy = Callable[[TensorDictBase], TensorDictBase]  # writes (team, "action")


@dataclass
class Played:
    results: list[dict[str, Any]]  # counted episodes, round-major (see the module doc)
    physics_resets_skipped: int = 0
    steps: int = 0  # env steps played
    info: dict = field(default_factory=dict)


class _Tally:
    """Per world: the running episode's returns and length, and the episodes counted towards the
    world's quota `need[i]` (physics resets and outcome-less ends skipped)."""

    def __init__(self, env, need: list[int]) -> None:
        self.teams, self.need = list(env.team_sizes), need
        B = len(need)
        self.ret = {t: torch.zeros(B, env.team_sizes[t]) for t in self.teams}
        self.length = torch.zeros(B, dtype=torch.long)
        self.counted: list[list[dict]] = [[] for _ in range(B)]
        self.skipped = 0

    def add(self, nxt: TensorDictBase, done: torch.Tensor, bar) -> None:
        """One env step's result `nxt` (td["next"]); `done` [B]: the worlds whose episode ended in it."""
        B = len(self.need)
        for t in self.teams:
            self.ret[t] += nxt[t, "reward"][..., 0].cpu()
        self.length += 1
        if not done.any():
            return
        outcome = nxt["outcome"].reshape(B).cpu()
        physics_reset = nxt.get("physics_reset", torch.zeros(B, dtype=torch.bool)).reshape(B).cpu()
        for i in done.nonzero().flatten().tolist():
            if len(self.counted[i]) < self.need[i]:
                if bool(physics_reset[i]) or int(outcome[i]) == 0:
                    self.skipped += 1
                else:
                    if bar is not None:
                        bar.update(1)
                    self.counted[i].append(self._result(nxt, i, int(outcome[i])))
            for t in self.teams:
                self.ret[t][i] = 0
            self.length[i] = 0

    def _result(self, nxt: TensorDictBase, i: int, outcome: int) -> dict[str, Any]:
        return {"outcome": outcome, "length": int(self.length[i]),
                **{f"{t}_return": float(self.ret[t][i].mean()) for t in self.teams},
                **{f"{t}_rank": float(nxt[t, "info", "rank"][i].float().mean()) for t in self.teams},
                "env": i, "episode": len(self.counted[i])}

    def complete(self) -> bool:
        return all(len(c) >= n for c, n in zip(self.counted, self.need))

    def results(self) -> list[dict[str, Any]]:
        """The counted episodes, round-major (every world's k-th before any world's (k+1)-th)."""
        B = len(self.need)
        return [self.counted[i][k] for k in range(max(self.need)) for i in range(B) if k < len(self.counted[i])]


def _progress_bar(label: str | None, episodes: int):
    if label is None:
        return None
    from tqdm import tqdm

    # over the episodes counted: the step bound is far above what most batches need
    return tqdm(total=episodes, desc=label, unit="episode", leave=False, file=sys.stderr)


@torch.no_grad()
def play(env, policy: Policy, episodes: int | None = None, *, max_steps: int | None = None, reset: bool = True,
         exploration: ExplorationType | None = None, on_reset: Callable[[TensorDictBase], None] | None = None,
         on_step: Callable[[TensorDictBase, int], bool | None] | None = None, progress: str | None = None) -> Played:
    """Play until `episodes` episodes are counted (default: one per world), or `max_steps` env steps
    (default: enough for every quota), or `on_step` asks to stop. `exploration`: the TorchRL
    exploration type to act under (e.g. DETERMINISTIC; None: as set outside). `progress`: the label
    of a progress bar over the episodes counted, with the env step beside it (none when None)."""
    B = env.batch_size[0]
    if episodes is None:
        episodes = B
    if not reset and episodes > B:
        raise ValueError(f"reset=False plays one episode per world: episodes={episodes} > {B} worlds")
    rounds, rem = divmod(episodes, B)
    tally = _Tally(env, [rounds + (i < rem) for i in range(B)])  # quotas: round-major, last round in world order
    max_steps = max_steps or (env.cfg.arena.episode_steps + 1) * (max(tally.need) + 2)
    finished = torch.zeros(B, dtype=torch.bool)  # reset=False: worlds whose one episode ended
    steps_done = 0
    context = set_exploration_type(exploration) if exploration is not None else contextlib.nullcontext()
    with context:
        td = env.reset()
        if on_reset is not None:
            on_reset(td)
        bar = _progress_bar(progress, episodes)
        for k in range(1, max_steps + 1):
            td = policy(td)
            if reset:
                td, td_next = env.step_and_maybe_reset(td)
            else:
                td = env.step(td)
                td_next = td["next"]
            steps_done = k
            done = td["next"]["done"].reshape(B).cpu()
            if not reset:
                done = done & ~finished
            tally.add(td["next"], done, bar)
            finished |= done
            if bar is not None and k % 50 == 0:
                bar.set_postfix(step=k, refresh=False)
            stop = on_step(td, k) if on_step is not None else False
            td = td_next
            if stop or (finished.all() if not reset else tally.complete()):
                break
        if bar is not None:
            bar.close()
    return Played(tally.results(), tally.skipped, steps_done)


__all__ = ["play", "Played", "Policy"]
