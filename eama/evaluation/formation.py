"""Formation metrics: the paper's cooperation by eye (Figure 11) measured per step and per episode.

Definitions and formulas: docs/formation.md. The metric functions take plain arrays (planar
positions, alive masks, ant-bug contact matrices) and batch over any leading dimensions:

    pairwise_spacing(ants_xy, alive)                 mean distance between alive ants [m]
    collinearity(ants_xy, alive)                     1 - lambda_min / lambda_max of their 2-D covariance
    encirclement(ants_xy, alive, bug_xy, near)       per bug: 1 - (largest angular gap of nearby ants) / 2 pi
    contact_counts(contacts, ants_alive)             per bug: number of alive ants touching it
    joint_pushes(contacts, ..., bug_xy, bug_xy_next) per bug: touched by >= 2 ants and moved outward

`ContactDetector` finds ant-bug contacts in a full-physics state with MuJoCo's own collision
detection (mj_setState + mj_forward on a private MjData), mapping geoms to agents through the
world's per-agent body ids. `FormationRecorder` wraps a SumoEnv (everything else passes through)
and records the metrics of every step it is driven through, so the same episodes that
`eama.evaluation.play.play_episodes` counts, or that `eama.envs.render.render_episode` renders, are
measured without another rollout; `summary(results)` aggregates them as eval/formation/* and
`series()` gives per-step curves for the render strip. Nothing here is imported by eama/envs.
"""
from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from eama.envs.settings import TEAMS
from eama.evaluation.probes import self_xy_index

NEAR = 1.5  # [m] ants within this planar distance of a bug count for its encirclement
OUTWARD_EPS = 1e-3  # [m] a bug "moved outward" when its distance from the centre grew by more than this in a step
CONTACT_TOL = 1e-4  # [m] contacts with penetration distance <= this count (MuJoCo reports dist <= margin)
METRICS = ("spacing", "collinearity", "coverage", "contact", "multi_contact", "joint_push")
DESCRIPTIONS = {
    "spacing": "mean pairwise distance of the alive ants [m]",
    "collinearity": "1 - lambda_min/lambda_max of the alive ants' 2-D position covariance (1: a rod)",
    "coverage": f"1 - largest angular gap / 2 pi of the ants within {NEAR} m around each alive bug (mean over bugs)",
    "contact": "fraction of steps in which some bug touches an ant (do the teams fight at all?)",
    "multi_contact": "fraction of steps in which some bug touches >= 2 ants",
    "joint_push": "fraction of steps in which a bug touched by >= 2 ants moves outward",
}
# What each per-episode metric can take: intervals over seeds are cut to it (eama/report.py).
RANGES = {"spacing": (0.0, math.inf), "collinearity": (0.0, 1.0), "coverage": (0.0, 1.0), "contact": (0.0, 1.0),
          "multi_contact": (0.0, 1.0), "joint_push": (0.0, 1.0), "joint_pushes": (0.0, math.inf)}


# ------------------------------------------------------------------ metric functions
def _as_mask(alive, shape) -> np.ndarray:
    return np.ones(shape, dtype=bool) if alive is None else np.asarray(alive, dtype=bool)


def pairwise_spacing(xy, alive=None) -> np.ndarray:
    """Mean distance over the pairs of alive ants. xy [..., m, 2], alive [..., m] -> [...]; NaN below 2 alive."""
    xy = np.asarray(xy, dtype=np.float64)
    alive = _as_mask(alive, xy.shape[:-1])
    d = np.linalg.norm(xy[..., :, None, :] - xy[..., None, :, :], axis=-1)  # [..., m, m]
    m = xy.shape[-2]
    upper = np.triu(np.ones((m, m), dtype=bool), 1)
    pair = alive[..., :, None] & alive[..., None, :] & upper
    n = pair.sum((-1, -2))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, (d * pair).sum((-1, -2)) / np.maximum(n, 1), np.nan)


def principal_variances(xy, alive=None) -> tuple[np.ndarray, np.ndarray]:
    """(lambda_max, lambda_min) of the (population) covariance of the alive points. xy [..., m, 2]."""
    xy = np.asarray(xy, dtype=np.float64)
    w = _as_mask(alive, xy.shape[:-1]).astype(np.float64)
    n = np.maximum(w.sum(-1), 1.0)
    mu = (xy * w[..., None]).sum(-2) / n[..., None]
    c = (xy - mu[..., None, :]) * np.sqrt(w)[..., None]
    sxx, syy = (c[..., 0] ** 2).sum(-1) / n, (c[..., 1] ** 2).sum(-1) / n
    sxy = (c[..., 0] * c[..., 1]).sum(-1) / n
    half_tr, root = (sxx + syy) / 2, np.sqrt(((sxx - syy) / 2) ** 2 + sxy ** 2)
    return half_tr + root, np.maximum(half_tr - root, 0.0)


def collinearity(xy, alive=None, min_spread: float = 1e-9) -> np.ndarray:
    """1 - lambda_min / lambda_max of the alive ants' planar covariance: 1 on a line, 0 for an isotropic
    spread (an equilateral triangle). NaN with fewer than 3 alive ants (2 points are always a line) or
    when they all stand on one point."""
    lmax, lmin = principal_variances(xy, alive)
    k = _as_mask(alive, np.asarray(xy).shape[:-1]).sum(-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where((k >= 3) & (lmax > min_spread), 1.0 - lmin / np.where(lmax > 0, lmax, 1.0), np.nan)


def encirclement(ants_xy, ants_alive, bug_xy, bugs_alive=None, near: float = NEAR) -> np.ndarray:
    """Angular coverage of each bug by the alive ants within `near` of it: 1 - g / (2 pi), g the largest
    angular gap between consecutive ants around the bug (the wrap-around gap included). 0 with fewer
    than 2 such ants; NaN for a bug that is not alive. ants_xy [..., m, 2], bug_xy [..., n, 2] -> [..., n]."""
    a = np.asarray(ants_xy, dtype=np.float64)
    b = np.asarray(bug_xy, dtype=np.float64)
    a_alive = _as_mask(ants_alive, a.shape[:-1])
    b_alive = _as_mask(bugs_alive, b.shape[:-1])
    rel = a[..., None, :, :] - b[..., :, None, :]  # [..., n, m, 2]
    dist = np.linalg.norm(rel, axis=-1)
    valid = a_alive[..., None, :] & (dist <= near)
    theta = np.where(valid, np.arctan2(rel[..., 1], rel[..., 0]), np.nan)
    srt = np.sort(theta, axis=-1)  # NaN last
    k = valid.sum(-1)
    inner = np.diff(srt, axis=-1)  # gaps between consecutive ants; NaN where a slot is not a nearby ant
    inner = np.where(np.isnan(inner), -np.inf, inner)
    inner_max = inner.max(-1) if inner.shape[-1] else np.full(k.shape, -np.inf)
    first = srt[..., 0]
    last = np.take_along_axis(srt, np.maximum(k - 1, 0)[..., None], axis=-1)[..., 0]
    wrap = first + 2 * math.pi - last
    gap = np.maximum(inner_max, wrap)
    cov = np.where(k >= 2, 1.0 - gap / (2 * math.pi), 0.0)
    return np.where(b_alive, cov, np.nan)


def contact_counts(contacts, ants_alive=None) -> np.ndarray:
    """Alive ants touching each bug. contacts [..., m, n] bool (ant i touches bug j) -> [..., n]."""
    c = np.asarray(contacts, dtype=bool)
    alive = _as_mask(ants_alive, c.shape[:-1])
    return (c & alive[..., :, None]).sum(-2)


def joint_pushes(contacts, ants_alive, bugs_alive, bug_xy, bug_xy_next, eps: float = OUTWARD_EPS) -> np.ndarray:
    """Per bug: alive, touched by >= 2 alive ants at t, and |p_{t+1}| - |p_t| > eps (moved away from the
    centre, towards the ring). -> [..., n] bool."""
    r0 = np.linalg.norm(np.asarray(bug_xy, dtype=np.float64), axis=-1)
    r1 = np.linalg.norm(np.asarray(bug_xy_next, dtype=np.float64), axis=-1)
    b_alive = _as_mask(bugs_alive, r0.shape)
    return b_alive & (contact_counts(contacts, ants_alive) >= 2) & (r1 - r0 > eps)


# ------------------------------------------------------------------ contacts from MuJoCo
class ContactDetector:
    """Ant-bug contacts of full-physics states of one world model (MuJoCo collision detection)."""

    def __init__(self, world) -> None:
        model = world.model
        self.model = model
        self.data = mujoco.MjData(model)
        self.m = len(world.team_agents("ants"))
        self.n = len(world.team_agents("bugs"))
        root_to_agent = {}
        for team in TEAMS:
            for a in world.team_agents(team):
                root_to_agent[int(model.body_rootid[a.torso])] = (team, a.index)
        self.geom_team = np.full(model.ngeom, -1)  # 0 ants, 1 bugs, -1 neither (the floor)
        self.geom_index = np.full(model.ngeom, -1)
        for g in range(model.ngeom):
            owner = root_to_agent.get(int(model.body_rootid[model.geom_bodyid[g]]))
            if owner is not None:
                self.geom_team[g] = TEAMS.index(owner[0])
                self.geom_index[g] = owner[1]
        # A conservative reach per agent (torso to its farthest geom plus that geom's bounding radius,
        # at the default pose): worlds whose closest ant-bug pair of torsos is farther apart than the two
        # reaches cannot touch and skip the collision pass.
        mujoco.mj_forward(model, self.data)
        self.torso = {t: np.array([a.torso for a in world.team_agents(t)]) for t in TEAMS}
        reach = np.zeros(model.nbody)
        for g in range(model.ngeom):
            root = int(model.body_rootid[model.geom_bodyid[g]])
            d = np.linalg.norm(self.data.geom_xpos[g] - self.data.xpos[root]) + model.geom_rbound[g]
            reach[root] = max(reach[root], d)
        self.reach = {t: reach[model.body_rootid[self.torso[t]]] * 1.5 for t in TEAMS}  # 1.5: joints may stretch
        self.qpos_adr = {t: np.array([world.qpos_offset + a.qpos[:2] for a in world.team_agents(t)]) for t in TEAMS}

    def may_touch(self, state: np.ndarray) -> bool:
        a = state[self.qpos_adr["ants"]]  # [m, 2]
        b = state[self.qpos_adr["bugs"]]
        d = np.linalg.norm(a[:, None] - b[None], axis=-1)
        return bool((d <= self.reach["ants"][:, None] + self.reach["bugs"][None]).any())

    def contacts(self, state, prefilter: bool = True) -> np.ndarray:
        """[m, n] bool: ant i touches bug j in this full-physics state (as in env.sim.state_t[b])."""
        state = np.asarray(state, dtype=np.float64)
        out = np.zeros((self.m, self.n), dtype=bool)
        if prefilter and not self.may_touch(state):
            return out
        mujoco.mj_setState(self.model, self.data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(self.model, self.data)
        nc = self.data.ncon
        if nc == 0:
            return out
        con = self.data.contact
        g1, g2, dist = np.asarray(con.geom1[:nc]), np.asarray(con.geom2[:nc]), np.asarray(con.dist[:nc])
        keep = dist <= CONTACT_TOL
        t1, t2 = self.geom_team[g1], self.geom_team[g2]
        i1, i2 = self.geom_index[g1], self.geom_index[g2]
        ab = keep & (t1 == 0) & (t2 == 1)
        ba = keep & (t1 == 1) & (t2 == 0)
        out[i1[ab], i2[ab]] = True
        out[i2[ba], i1[ba]] = True
        return out

    def batch(self, states, prefilter: bool = True) -> np.ndarray:
        """[B, nstate] -> [B, m, n]."""
        states = np.asarray(states, dtype=np.float64)
        return np.stack([self.contacts(s, prefilter) for s in states]) if len(states) else \
            np.zeros((0, self.m, self.n), dtype=bool)


# ------------------------------------------------------------------ recording an env
def step_metrics(ants_xy, ants_alive, bugs_xy, bugs_alive, contacts, bugs_xy_next, near: float = NEAR
                 ) -> dict[str, np.ndarray]:
    """Every per-step metric of a batch of worlds at one step: each [B] (NaN where undefined)."""
    cov = encirclement(ants_xy, ants_alive, bugs_xy, bugs_alive, near)  # [B, n], NaN for bugs out of play
    ok = ~np.isnan(cov)
    coverage = np.where(ok.any(-1), np.where(ok, cov, 0.0).sum(-1) / np.maximum(ok.sum(-1), 1), np.nan)
    counts = np.where(bugs_alive, contact_counts(contacts, ants_alive), 0)
    return {"spacing": pairwise_spacing(ants_xy, ants_alive),
            "collinearity": collinearity(ants_xy, ants_alive),
            "coverage": coverage,
            "contact": (counts >= 1).any(-1).astype(np.float64),
            "multi_contact": (counts >= 2).any(-1).astype(np.float64),
            "joint_push": joint_pushes(contacts, ants_alive, bugs_alive, bugs_xy, bugs_xy_next).any(-1)
            .astype(np.float64)}


class FormationRecorder:
    """A SumoEnv that measures formations on every step it is driven through (attribute access passes
    through to the env). `keep_series` keeps the per-step values of env 0's first episode."""

    def __init__(self, env, near: float = NEAR, keep_series: bool = False) -> None:
        self._env = env
        self._near = near
        self._detector = ContactDetector(env.world)
        sizes = env.team_sizes
        self._xy_idx = {t: self_xy_index(sizes["ants"], sizes["bugs"], t) for t in TEAMS}
        B = env.batch_size[0]
        self._sums = {k: np.zeros(B) for k in METRICS}
        self._counts = {k: np.zeros(B) for k in METRICS}
        self._pushes = np.zeros(B)
        self._steps = np.zeros(B)
        self.episodes: list[list[dict[str, Any]]] = [[] for _ in range(B)]  # every finished episode, per env
        self._keep_series = keep_series
        self._series: dict[str, list] = {"t": [], **{k: [] for k in METRICS}}
        self._series_done = False

    def __getattr__(self, name):  # everything else is the env's
        return getattr(self._env, name)

    # ---- the two stepping entry points of play_episodes and render_episode
    def step(self, td):
        before = self._observe(td)
        contacts = self._detector.batch(self._env.sim.state_t.cpu().numpy())
        out = self._env.step(td)
        self._record(before, contacts, out["next"])
        return out

    def step_and_maybe_reset(self, td):
        before = self._observe(td)
        contacts = self._detector.batch(self._env.sim.state_t.cpu().numpy())
        out, out_next = self._env.step_and_maybe_reset(td)
        self._record(before, contacts, out["next"])
        return out, out_next

    def _observe(self, td) -> dict[str, np.ndarray]:
        out = {}
        for t in TEAMS:
            out[f"{t}_xy"] = td[t, "observation"][..., self._xy_idx[t]].double().cpu().numpy()
            out[f"{t}_alive"] = td[t, "info", "alive"][..., 0].bool().cpu().numpy()
        out["t"] = td["episode_step"].reshape(-1).cpu().numpy() if "episode_step" in td.keys() else None
        return out

    def _record(self, before, contacts, nxt) -> None:
        bugs_next = nxt["bugs", "observation"][..., self._xy_idx["bugs"]].double().cpu().numpy()
        m = step_metrics(before["ants_xy"], before["ants_alive"], before["bugs_xy"], before["bugs_alive"], contacts,
                         bugs_next, self._near)
        for k, v in m.items():
            ok = ~np.isnan(v)
            self._sums[k] += np.where(ok, v, 0.0)
            self._counts[k] += ok
        self._pushes += m["joint_push"]
        self._steps += 1
        if self._keep_series and not self._series_done:
            self._series["t"].append(int(before["t"][0]) if before["t"] is not None else len(self._series["t"]))
            for k in METRICS:
                self._series[k].append(float(m[k][0]))
        done = nxt["done"].reshape(-1).cpu().numpy()
        if done.any():
            outcome = nxt["outcome"].reshape(-1).cpu().numpy()
            reset = nxt.get("physics_reset", None)
            reset = reset.reshape(-1).cpu().numpy() if reset is not None else np.zeros_like(done)
            for i in np.flatnonzero(done):
                rec = {k: (self._sums[k][i] / self._counts[k][i]) if self._counts[k][i] else float("nan")
                       for k in METRICS}
                rec.update(joint_pushes=float(self._pushes[i]), steps=int(self._steps[i]),
                           counted=bool(not reset[i] and outcome[i] != 0))
                self.episodes[i].append(rec)
                for k in METRICS:
                    self._sums[k][i] = self._counts[k][i] = 0.0
                self._pushes[i] = self._steps[i] = 0.0
            if done[0]:
                self._series_done = True

    # ---- results
    def counted(self, results: list[dict]) -> list[dict[str, Any]]:
        """The formation records of the episodes play_episodes counted (its results carry env, episode)."""
        per_env = [[e for e in eps if e["counted"]] for eps in self.episodes]
        return [per_env[r["env"]][r["episode"]] for r in results]

    def summary(self, results: list[dict], prefix: str = "eval/formation/") -> dict[str, float]:
        """Mean over the counted episodes of each per-episode metric (episodes where it is undefined,
        e.g. collinearity with < 3 ants, are left out; NaN if none)."""
        recs = self.counted(results)
        out = {}
        for k in (*METRICS, "joint_pushes"):
            vals = [r[k] for r in recs if not math.isnan(r[k])]
            out[f"{prefix}{k}"] = sum(vals) / len(vals) if vals else float("nan")
        out[f"{prefix}episodes"] = float(len(recs))
        return out

    def series(self) -> dict[str, tuple[list[int], list[float]]]:
        """Per-step values of env 0's first episode: {metric: (timesteps, values)}."""
        t = self._series["t"]
        return {k: (list(t), list(self._series[k])) for k in METRICS}


__all__ = ["pairwise_spacing", "principal_variances", "collinearity", "encirclement", "contact_counts",
           "joint_pushes", "step_metrics", "ContactDetector", "FormationRecorder", "METRICS", "DESCRIPTIONS", "NEAR", "RANGES"]
