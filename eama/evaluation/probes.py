"""Reward probes: the curriculum's stage-1 reward measured for every team, whatever reward it trains on.

The paper's Figures 5, 12 and 14 plot the stage-1 reward of curriculum *and* non-curriculum ants
over the first 1000 epochs, but a team on the composite reward is never paid the stage-1 term, so
the env does not compute it for that team. The stage-1 term needs only planar positions, which every
agent observes about itself ("Self.x", "Self.y" of the observation layout), so it is recomputed here
from each collected batch with the env's own term functions (eama.envs.rewards.TERMS) and the
stage-1 preset's scales, on the same live agent-steps the env pays (alive at t, no physics reset),
and over the episodes EpisodeStats counts (a reset, or an end without an outcome, is no game):

    collection/<team>/probe/stage1_reward          mean per live agent-step
    collection/<team>/probe/stage1_episode_reward  mean per-agent return of the episodes finished this epoch
    collection/<team>/probe/stage1_episode_reward_public  the same episodes in the public code's accounting

The public accounting (docs/environment.md, row 28) is the term between the previous episode's end
positions and this one's, per agent (the public reward, paid after elimination and across a world's
late reset, telescopes to it; eama parks an eliminated body, so nothing after its elimination is
modelled): each world's first episode of a collector starts from its spawn, where the two agree.

For a team that *is* on the stage-1 reward these equal collection/<team>/reward and
collection/<team>/episode_reward (tests/test_study_probes.py checks it on a real batch).
"""
from __future__ import annotations

from types import SimpleNamespace

import torch
from tensordict import TensorDictBase

from eama.envs.layout import observation_layout
from eama.envs.settings import TEAMS

POSITION_TERMS = ("center_progress", "center_progress_sq")  # terms computable from planar positions alone


def no_game_steps(data: TensorDictBase) -> torch.Tensor:
    """[B, T] world-steps that are no game (a physics reset, or an episode end without an outcome): left out
    of every episode statistic, in training (EpisodeStats) and in the probe alike."""
    B, T = data.batch_size[:2]
    nxt = data["next"]
    reset = nxt.get("physics_reset", torch.zeros(B, T, dtype=torch.bool)).reshape(B, T).bool()
    if "outcome" in nxt.keys():
        reset = reset | (nxt["done"].reshape(B, T).bool() & (nxt["outcome"].reshape(B, T) == 0))
    return reset


def self_xy_index(num_ants: int, num_bugs: int, team: str) -> list[int]:
    """Observation indices of the observer's own planar position (the same for every agent of a team)."""
    names = {e.name: e.index for e in observation_layout(num_ants, num_bugs, team, 0)}
    return [names["Self.x"], names["Self.y"]]


class StageOneProbe:
    """Stateful across batches (episodes span epochs): call once per collected batch [B, T]."""

    def __init__(self, team_sizes: dict[str, int], num_envs: int, scales: dict[str, float] | None = None,
                 profile: str = "authors") -> None:
        from eama.envs.profiles import get_profile

        self.scales = dict(get_profile(profile).reward("stage1").scales if scales is None else scales)
        unsupported = set(self.scales) - set(POSITION_TERMS)
        if unsupported:
            raise ValueError(f"the stage-1 probe computes only {POSITION_TERMS} from positions; the stage-1 reward "
                             f"has {sorted(unsupported)} too")
        self.team_sizes = dict(team_sizes)
        m, n = team_sizes["ants"], team_sizes["bugs"]
        self.xy_index = {t: self_xy_index(m, n, t) for t in TEAMS}
        self.ret = {t: torch.zeros(num_envs, team_sizes[t], dtype=torch.float64) for t in TEAMS}
        self.prev_end: dict[str, torch.Tensor | None] = {t: None for t in TEAMS}  # [B, n, 2]: the last episode's end

    def running_state(self) -> dict:
        """Copies of the running episodes' sums and last episode ends (None: none seen yet)."""
        return {"ret": {t: v.cpu().clone() for t, v in self.ret.items()},
                "prev_end": {t: None if v is None else v.cpu().clone() for t, v in self.prev_end.items()}}

    def load_running_state(self, state: dict) -> None:
        self.ret = {t: v.clone() for t, v in state["ret"].items()}
        self.prev_end = {t: None if v is None else v.clone() for t, v in state["prev_end"].items()}

    def reward(self, xy: torch.Tensor, prev_xy: torch.Tensor) -> torch.Tensor:
        """The stage-1 reward of moving from `prev_xy` to `xy` ([..., 2] -> [...]), the env's own terms."""
        from eama.envs.rewards import TERMS

        frame = SimpleNamespace(xy=xy, prev_xy=prev_xy)
        return sum(scale * TERMS[name](frame) for name, scale in self.scales.items())

    def step_rewards(self, data: TensorDictBase, team: str, no_game: torch.Tensor | None = None) -> torch.Tensor:
        """[B, T, n] stage-1 reward of every agent-step (0 where the env would pay nothing)."""
        no_game = no_game_steps(data) if no_game is None else no_game
        idx = self.xy_index[team]
        r = self.reward(data["next", team, "observation"][..., idx].double(), data[team, "observation"][..., idx].double())
        return torch.where(self._live(data, team, no_game), r, torch.zeros_like(r))

    def _live(self, data: TensorDictBase, team: str, no_game: torch.Tensor) -> torch.Tensor:
        """[B, T, n] the agent-steps the env pays: alive at t, in a world-step that is a game."""
        return data[team, "info", "alive"][..., 0].bool() & ~no_game[..., None]

    @torch.no_grad()
    def __call__(self, data: TensorDictBase, no_game: torch.Tensor | None = None) -> dict[str, float]:
        """`no_game`: the batch's no_game_steps, where the caller has them already."""
        out: dict[str, float] = {}
        B, T = data.batch_size[:2]
        done = data["next", "done"].reshape(B, T).bool()
        no_game = no_game_steps(data) if no_game is None else no_game
        self.ret = {t: v.to(done.device) for t, v in self.ret.items()}  # beside the batches (a learner on a GPU)
        keys = set(data.keys(include_nested=True))
        for team in TEAMS:
            if (team, "observation") not in keys or ("next", team, "observation") not in keys:
                continue  # a batch without observations (hand-built statistics tests): nothing to measure
            r = self.step_rewards(data, team, no_game)
            live = self._live(data, team, no_game)
            out[f"collection/{team}/probe/stage1_reward"] = float(r[live].mean()) if live.any() else 0.0
            idx = self.xy_index[team]
            if self.prev_end[team] is None:  # a collector's first batch: its episodes began at these spawns
                self.prev_end[team] = data[team, "observation"][:, 0][..., idx].double()
            self.prev_end[team] = self.prev_end[team].to(done.device)
            finished: list[float] = []
            public: list[float] = []
            for s in range(T):
                self.ret[team] += r[:, s]
                d = done[:, s]
                if d.any():  # an episode cut short by a reset is no game: not counted, started afresh
                    game = d & ~no_game[:, s]
                    end = data["next", team, "observation"][:, s][..., idx].double()  # frozen where an agent left
                    finished += self.ret[team][game].mean(-1).tolist()
                    public += self.reward(end[game], self.prev_end[team][game]).mean(-1).tolist()
                    self.ret[team][d] = 0.0
                    self.prev_end[team][d] = end[d]
            if finished:
                out[f"collection/{team}/probe/stage1_episode_reward"] = sum(finished) / len(finished)
                out[f"collection/{team}/probe/stage1_episode_reward_public"] = sum(public) / len(public)
        return out


__all__ = ["StageOneProbe", "no_game_steps", "self_xy_index"]
