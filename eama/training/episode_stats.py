"""Training-time statistics of collected batches: per-step rewards and reward terms, finished
episodes' returns, lengths, ranks and outcomes, elimination order, and win/draw/loss rates over the
most recent episodes of the stage (a window kept across batches and checkpoints, emptied when a new
curriculum stage starts: eama.training.experiment)."""
from __future__ import annotations

import collections

import torch
from tensordict import TensorDictBase

from eama.envs.settings import TEAMS
from eama.envs.specs import reward_terms
from eama.evaluation.probes import StageOneProbe, no_game_steps

RECENT = 200  # episodes in the logged win/draw/loss window (checkpointed as counters["recent_outcomes"])


class EpisodeStats:
    """`stats(batch) -> {collection/...: float}` for [num_envs, horizon] batches of one collector.

    Episodes run across batches, so returns, lengths and first eliminations are accumulated per world
    (`reset(num_envs)` at every new collector); `recent` holds the outcomes of the last RECENT
    episodes and `episodes` counts every finished episode with a game result."""

    def __init__(self, team_sizes: dict[str, int], profile: str) -> None:
        self.team_sizes, self.profile = dict(team_sizes), profile
        self.recent: collections.deque = collections.deque(maxlen=RECENT)
        self.reset(1)

    def reset(self, num_envs: int, new_stage: bool = False) -> None:
        """Start `num_envs` running episodes afresh (a new collector); `new_stage`: a curriculum stage begins,
        so the win/draw/loss window is emptied too (a stage's rates count its own episodes)."""
        if new_stage:
            self.recent.clear()
        self._ret = {t: torch.zeros(num_envs, n) for t, n in self.team_sizes.items()}
        self._len = torch.zeros(num_envs, dtype=torch.long)
        # episode step (1-based) of each team's first elimination in the running episode; 0: none yet
        self._first_out = {t: torch.zeros(num_envs, dtype=torch.long) for t in self.team_sizes}
        self._probe = StageOneProbe(  # stage-1 reward of every team, for the study figures
            self.team_sizes, num_envs, profile=self.profile)

    def running_state(self) -> dict:
        """Copies of the running episodes' accumulators (a resume that goes on with the same episodes
        puts them back with `load_running_state`; the recent outcomes travel in the counters)."""
        return {"ret": {t: v.cpu().clone() for t, v in self._ret.items()}, "len": self._len.cpu().clone(),
                "first_out": {t: v.cpu().clone() for t, v in self._first_out.items()}, "probe": self._probe.running_state()}

    def load_running_state(self, state: dict) -> None:
        self._ret = {t: v.clone() for t, v in state["ret"].items()}
        self._len = state["len"].clone()
        self._first_out = {t: v.clone() for t, v in state["first_out"].items()}
        self._probe.load_running_state(state["probe"])

    def _follow(self, device: torch.device) -> None:
        """Keep the per-world accumulators where the batches are (a learner on a GPU)."""
        if self._len.device != device:
            self._ret = {t: v.to(device) for t, v in self._ret.items()}
            self._len = self._len.to(device)
            self._first_out = {t: v.to(device) for t, v in self._first_out.items()}

    @torch.no_grad()
    def __call__(self, data: TensorDictBase) -> dict[str, float]:
        """Per-team reward (live agent-steps) and reward terms; finished episodes' returns, length,
        outcome and elimination ranks; win/draw/loss rates over the last RECENT episodes.

        Elimination order, from the (team, "info", "alive") transitions (alive at t, not alive at t+1) of the
        episodes finished this batch with a game result (physics resets left out), tracked across
        batches: collection/first_out_{ants,bugs} (fraction of episodes whose first elimination
        includes an agent of that team; a simultaneous ant and bug elimination counts for both),
        collection/first_out_none (no elimination at all), and collection/{team}/first_elimination_step
        (mean episode step of the team's first elimination, over the episodes in which it lost one).

        World-steps cut short by a physics reset are counted (collection/physics_resets) and left out
        of the per-step rewards and of every episode statistic (returns, lengths, ranks, outcomes),
        as evaluation does: a reset is no game result."""
        nxt = data["next"]
        B, T = data.batch_size[:2]
        self._follow(nxt["done"].device)
        done = nxt["done"].reshape(B, T)
        outcome = nxt["outcome"].reshape(B, T)
        reset = no_game_steps(data)  # a physics reset, or an episode end without an outcome: no game result
        m = {"collection/physics_resets": float(reset.sum()), **self._step_rewards(data, reset)}
        finished = collections.defaultdict(list)
        for s in range(T):
            self._advance(data, s)
            d = done[:, s]
            if d.any():
                self._finish(nxt, s, d.nonzero().flatten(), reset, outcome, finished)
        for k, v in finished.items():
            if k != "outcome" and v:
                m[f"collection/{k}"] = sum(v) / len(v)
        m["collection/episodes_finished"] = float(len(finished["episode_length"]))
        if self.recent:
            n = len(self.recent)
            m["collection/ants_win_rate"] = sum(o == 1 for o in self.recent) / n
            m["collection/bugs_win_rate"] = sum(o == 2 for o in self.recent) / n
            m["collection/draw_rate"] = sum(o == 3 for o in self.recent) / n
        m.update(self._probe(data, reset))  # collection/<team>/probe/stage1_* (eama/evaluation/probes.py)
        return m

    @staticmethod
    def _step_rewards(data: TensorDictBase, reset: torch.Tensor) -> dict[str, float]:
        """Per team: the mean reward and reward terms over live agent-steps (physics resets left
        out), and the fraction of agent-steps alive."""
        m: dict[str, float] = {}
        nxt = data["next"]
        for t in TEAMS:
            alive = data[t, "info", "alive"].bool()
            live = alive & ~reset[:, :, None, None]
            r = nxt[t, "reward"]
            m[f"collection/{t}/reward"] = float(r[live].mean()) if live.any() else 0.0
            for name, term in reward_terms(nxt, t).items():  # (t, "info", "reward_<name>")
                m[f"collection/{t}/reward/{name}"] = float(term[live].mean()) if live.any() else 0.0
            m[f"collection/{t}/alive_fraction"] = float(alive.float().mean())
        return m

    def _advance(self, data: TensorDictBase, s: int) -> None:
        """Step s of the batch into the running episodes: returns, lengths, first eliminations."""
        nxt = data["next"]
        for t in TEAMS:
            self._ret[t] += nxt[t, "reward"][:, s, :, 0]
        self._len += 1
        for t in TEAMS:
            out = (data[t, "info", "alive"][:, s].bool() & ~nxt[t, "info", "alive"][:, s].bool()).flatten(1).any(1)
            first = out & (self._first_out[t] == 0)
            self._first_out[t][first] = self._len[first]

    def _finish(self, nxt: TensorDictBase, s: int, idx: torch.Tensor, reset: torch.Tensor, outcome: torch.Tensor,
                finished: dict[str, list]) -> None:
        """The episodes of worlds `idx` ended at step s: record those with a game result in
        `finished` (and the recent window), then start every one afresh."""
        real = idx[~reset[idx, s]]  # episodes with a game result
        for t in TEAMS:
            finished[f"{t}/episode_reward"] += self._ret[t][real].mean(-1).tolist()
            finished[f"{t}/rank"] += nxt[t, "info", "rank"][real, s].float().mean((-1, -2)).tolist()
            self._ret[t][idx] = 0
        finished["episode_length"] += self._len[real].tolist()
        self._len[idx] = 0
        for i, o in zip(real.tolist(), outcome[real, s].tolist()):
            self.recent.append(o)
            finished["outcome"].append(o)
            first = {t: int(self._first_out[t][i]) for t in TEAMS}
            earliest = min((v for v in first.values() if v > 0), default=0)
            for t in TEAMS:
                finished[f"first_out_{t}"].append(float(earliest > 0 and first[t] == earliest))
                if first[t] > 0:
                    finished[f"{t}/first_elimination_step"].append(first[t])
            finished["first_out_none"].append(float(earliest == 0))
        for t in TEAMS:
            self._first_out[t][idx] = 0


__all__ = ["RECENT", "EpisodeStats"]
