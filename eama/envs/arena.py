"""The sumo arena as a natively batched TorchRL `EnvBase` with one sub-TensorDict per team.

Rules (paper section 5.1, appendices A.2/A.3):
- ring radius R(t) = R0 (1 - t / T); an agent whose planar distance from the origin exceeds
  R(t) is eliminated. Eliminated agents are removed from play: they are parked far outside the
  ring (so their bodies never touch the living again) and their actions are ignored. The others
  keep observing them frozen at the state in which they left the ring.
- ranks: agents eliminated at the same step share rank = number of agents alive just before it
  (the first out gets the worst rank); survivors at the end share rank 1.
- the episode ends when a team is wiped out or when time runs out at `arena.last_step` (T, or
  T - 1 in the authors profile). Running out of time is `terminated` (the game is over) or
  `truncated` (the value is bootstrapped), per `arena.timeout`. Outcome: 1 ants win, 2 bugs win,
  3 draw (both wiped out at the same step, or both alive at the end).
- a finished world stays finished until it is reset: stepping it again changes nothing (same
  outcome, done again, zero rewards, no physics).
- a world whose physics diverges (non-finite state, |qvel| > max_qvel, MuJoCo's own reset, or a
  buffer overflow or bad acceleration flagged by MuJoCo Warp) keeps its pre-step state (respawned
  at once if even that is not finite) and is reported truncated (done) with `physics_reset` = True
  and zero rewards, so the collector's reset respawns it; the other worlds carry on untouched.

The game's tensors live on the simulator's device (the CPU for physics.backend c, the warp
backend's device otherwise); only the seeded spawn draws happen on the CPU, so a seed spawns the
same worlds on any device.
"""
from __future__ import annotations

import math
import secrets

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from eama.envs.config import EnvConfig
from eama.envs.indices import IndexTables
from eama.envs.observations import ObservationBuilder, Quantities
from eama.envs.rewards import TeamFrame, compute_terms
from eama.envs.settings import TEAMS
from eama.envs.simulator import make_simulator
from eama.envs.specs import arena_specs, observation_td, reward_term_key, team_action
from eama.envs.world import build_world

OUTCOME_ONGOING, OUTCOME_ANTS, OUTCOME_BUGS, OUTCOME_DRAW = 0, 1, 2, 3


class SumoEnv(IndexTables, EnvBase):
    """m Ants vs n Bugs. Keys per team: observation, action, reward, done, terminated, and the
    extras under (team, "info"): alive, rank, reward_<term>; root: done, terminated, truncated,
    outcome, episode_step, physics_reset. `group_map`: {"ants": ["ants_0", ..], "bugs": [..]}."""

    batch_locked = True

    def __init__(self, cfg: EnvConfig, num_envs: int = 1, seed: int | None = 0, device: str | torch.device = "cpu") -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        world = build_world(cfg)
        sim = make_simulator(world, num_envs, cfg.physics, device)
        # warp: the env's device is the simulator's; c: the game runs on the CPU and hands its tensors to `device`
        super().__init__(device=sim.device if cfg.physics.backend == "warp" else device,
                         batch_size=torch.Size([num_envs]))
        self.cfg = cfg
        self.num_envs = num_envs
        self.world, self.sim = world, sim
        self._dev = sim.device  # where the game's tensors live
        self.obs_builder = ObservationBuilder(self.world, cfg).to(self._dev)
        self.team_sizes = cfg.team_sizes
        self.num_agents = sum(self.team_sizes.values())
        self.reward_params = {t: cfg.reward(t) for t in TEAMS}  # (scales, r_win, rank_spread)
        self.reward_scales = {t: p[0] for t, p in self.reward_params.items()}
        self._init_indices()
        self._make_specs()
        self.rng = torch.Generator()
        self._set_seed(seed)
        # Episode state ([B] or [B, A], on the simulator's device)
        B, A, dev = num_envs, self.num_agents, self._dev
        self.step_count = torch.zeros(B, dtype=torch.long, device=dev)
        self.alive = torch.ones(B, A, dtype=torch.bool, device=dev)
        self.rank = torch.zeros(B, A, dtype=torch.long, device=dev)
        self.frozen_state = torch.zeros(B, self.world.nstate, dtype=torch.float64, device=dev)
        # Worlds whose episode has ended (done) and that wait for a reset; their final flags.
        self.ended = torch.zeros(B, dtype=torch.bool, device=dev)
        self.final_flags = torch.zeros(B, 4, dtype=torch.long, device=dev)  # outcome, terminated, truncated, physics_reset
        self.final_agent_term = torch.zeros(B, self.num_agents, dtype=torch.bool, device=dev)
        self.prev_xy = torch.zeros(B, A, 2, dtype=torch.float64, device=dev)
        self.physics_resets_total = 0
        self._reset_worlds(torch.ones(B, dtype=torch.bool, device=dev))

    # ------------------------------------------------------------------ setup
    def _make_specs(self) -> None:
        self.observation_spec, self.action_spec, self.reward_spec, self.done_spec = arena_specs(
            self.num_envs, self.obs_builder.obs_dim, self.team_sizes, self.act_dims, self.reward_scales)

    def _set_seed(self, seed: int | None) -> None:
        # seed=None: fresh entropy without touching torch's global generator
        self.rng.manual_seed(int(seed) if seed is not None else secrets.randbits(63))

    # ------------------------------------------------------------------ physics helpers
    def radius(self, step: torch.Tensor) -> torch.Tensor:
        return self.cfg.arena.ring_radius(step.to(torch.float64))

    def _reset_worlds(self, mask: torch.Tensor) -> None:
        """Fresh spawn for the worlds in `mask` [B] bool, from the env's seeded generator."""
        ids = mask.to(self._dev).nonzero().squeeze(-1)
        if ids.numel() == 0:
            return
        k, A, dev, g = ids.numel(), self.num_agents, self._dev, self.rng
        arena = self.cfg.arena
        lo, hi = arena.spawn_margin
        nj = self._neutral_joints.numel()
        # Drawn on the CPU from the env's generator (the same spawns on every device), in this order.
        draws = [torch.rand(shape, generator=g, dtype=torch.float64).to(dev)
                 for shape in ((k, 1), (k, A, 2 if arena.spawn_per_axis else 1), (k, A), (k, nj))]
        phase, margin, yaw, noise = draws[0] * 2 * math.pi, draws[1], (draws[2] * 2 - 1) * math.pi, draws[3] * 2 - 1
        angle = phase + 2 * math.pi * torch.arange(A, dtype=torch.float64, device=dev) / A  # equal angles, random phase
        r1 = arena.ring_radius(1)  # the ring after the first step
        r = r1 - lo - margin * (hi - lo)
        joints = torch.clamp(self._neutral_joints + noise * self._joint_noise, self._joint_lo, self._joint_hi)
        state = torch.zeros(k, self.world.nstate, dtype=torch.float64, device=dev)
        root = torch.stack([r[..., 0] * angle.cos(), r[..., -1] * angle.sin(), self._spawn_height.expand(k, A),
                            (yaw / 2).cos(), torch.zeros_like(yaw), torch.zeros_like(yaw), (yaw / 2).sin()], -1)
        state[:, self._root_qpos] = root
        state[:, self.obs_builder.joint_qpos] = joints
        if self._has_vel_noise:
            vel = (torch.rand(k, nj, generator=g, dtype=torch.float64).to(dev) * 2 - 1) * self._joint_vel_noise
            state[:, self.obs_builder.joint_qvel] = vel
        self.sim.state_t[ids] = state
        self.step_count[ids] = 0
        self.alive[ids] = True
        self.rank[ids] = 0
        self.frozen_state[ids] = state
        self.prev_xy[ids] = root[..., :2]
        self.ended[ids] = False
        self.final_flags[ids] = 0
        self.final_agent_term[ids] = False

    # The worlds as they stand between two steps: what a resumed training needs to go on with the same
    # episodes (eama/training/carry.py). The physics state is all a step starts from: each control step's
    # rollout begins with a zero warm-start (mujoco.rollout without initial_warmstart).
    EPISODE_TENSORS = ("step_count", "alive", "rank", "frozen_state", "ended", "final_flags", "final_agent_term",
                       "prev_xy")

    def episode_state(self) -> dict:
        """Copies of every world's physics state and episode tensors, and the spawn generator's state."""
        out = {name: getattr(self, name).detach().cpu().clone() for name in self.EPISODE_TENSORS}
        return {**out, "physics": self.sim.state_t.detach().cpu().clone(), "rng": self.rng.get_state(),
                "physics_resets_total": int(self.physics_resets_total)}

    def load_episode_state(self, state: dict) -> None:
        """Put back what `episode_state` took (the same scenario and number of worlds; ValueError if not)."""
        if tuple(state["physics"].shape) != tuple(self.sim.state_t.shape):
            raise ValueError(f"episode state of physics shape {tuple(state['physics'].shape)} does not fit this "
                             f"env's {tuple(self.sim.state_t.shape)} ({self.num_envs} worlds of {self.world.nstate})")
        for name in self.EPISODE_TENSORS:
            getattr(self, name).copy_(state[name])
        self.sim.state_t.copy_(state["physics"])
        self.rng.set_state(state["rng"])
        self.physics_resets_total = int(state["physics_resets_total"])

    def _view_state(self) -> torch.Tensor:
        """Physics state with eliminated agents replaced by their state at elimination."""
        hidden = ~self.alive.gather(1, self._state_owner.clamp_min(0).expand(self.num_envs, -1)) & self._agent_state
        return torch.where(hidden, self.frozen_state, self.sim.state_t)

    # ------------------------------------------------------------------ TorchRL API
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        # A world is reset when the root or any team asks for it (a world holds both teams, so a
        # team cannot be reset alone); no `_reset` entry at all resets every world.
        present = () if tensordict is None else tensordict.keys(include_nested=True)
        keys = [k for k in ("_reset", *((t, "_reset") for t in TEAMS)) if k in present]
        B, dev = self.num_envs, self._dev
        mask = torch.zeros(B, dtype=torch.bool, device=dev) if keys else torch.ones(B, dtype=torch.bool, device=dev)
        for k in keys:
            mask |= tensordict.get(k).to(dev).reshape(B, -1).any(-1)
        self._reset_worlds(mask)
        out = self.observe()
        false = torch.zeros(self.num_envs, 1, dtype=torch.bool, device=dev)
        out.update({"done": false, "terminated": false.clone(), "truncated": false.clone()})
        for team in TEAMS:
            n = self.team_sizes[team]
            f = torch.zeros(self.num_envs, n, 1, dtype=torch.bool, device=dev)
            out[team].update({"done": f, "terminated": f.clone()})
        return self._hand_out(out)

    def _hand_out(self, out: TensorDict) -> TensorDict:
        """`out` on the env's device (a copy only for the c backend with a device other than the CPU)."""
        return out.to(self.device) if self.device != self._dev else out

    def observe(self) -> TensorDict:
        """Observations of the current physics state (no step): used by reset, tests and tools
        that place a state by hand in `env.sim.state_t`."""
        radius = self.radius(self.step_count)
        q = self.obs_builder.quantities(self._view_state(), radius)
        return self._observation_td(q, radius, physics_reset=torch.zeros(self.num_envs, dtype=torch.bool, device=self._dev))

    def _actions_to_ctrl(self, tensordict: TensorDictBase) -> torch.Tensor:
        parts = []
        for team in TEAMS:
            action = team_action(tensordict, team, (self.num_envs, self.team_sizes[team], self.act_dims[team]))
            parts.append(action.reshape(self.num_envs, -1))
        # Clipping to the action bounds is the field's norm (documented in docs/environment.md).
        a = torch.cat(parts, dim=1).to(self._dev, torch.float64).clamp(-1.0, 1.0)
        # Eliminated agents get the zero action (their bodies are parked out of play anyway).
        a = a * self.alive.gather(1, self._joint_owner.expand(self.num_envs, -1))
        return self._ctrl_lo + (a + 1.0) * 0.5 * self._ctrl_span

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        ctrl = self._actions_to_ctrl(tensordict)
        ended = self.ended.clone()  # done before this step and not reset since: they stay as they are
        diverged = self._simulate(ctrl, ended)

        playing = ~diverged & ~ended
        self.step_count += (~ended).long()
        radius = self.radius(self.step_count)
        alive_before = self.alive.clone()
        state = self.sim.state_t
        xy = state[:, self.obs_builder.root_pos[:, :2]]
        arena = self.cfg.arena
        timed_out = (self.step_count >= arena.last_step) & playing
        ring_on = playing & (arena.eliminate_at_end | (self.step_count < arena.last_step))
        out_now = alive_before & (xy.norm(dim=-1) > radius[:, None]) & ring_on[:, None]
        n_alive_before = alive_before.sum(1, keepdim=True)
        self.rank = torch.where(out_now, n_alive_before, self.rank)
        alive_after = alive_before & ~out_now
        if out_now.any():
            self._eliminate(out_now)
        self.alive = alive_after

        team_alive = {t: alive_after[:, self._team_agents[t]].any(1) for t in TEAMS}
        # a diverged world is no game result, even on the last step: it is truncated, not over
        over = (~team_alive["ants"] | ~team_alive["bugs"] | timed_out) & playing
        survivors_final = over[:, None] & alive_after
        self.rank = torch.where(survivors_final, torch.ones_like(self.rank), self.rank)
        finished = out_now | survivors_final
        outcome = torch.where(team_alive["ants"] & ~team_alive["bugs"], OUTCOME_ANTS,
                              torch.where(team_alive["bugs"] & ~team_alive["ants"], OUTCOME_BUGS, OUTCOME_DRAW))
        outcome = torch.where(over, outcome, OUTCOME_ONGOING)

        q = self.obs_builder.quantities(self._view_state(), radius)
        rewards, terms = self._rewards(q, alive_before & playing[:, None], finished)
        self.prev_xy = q.xy.clone()

        outcome, terminated, truncated, agent_term, done, cut = self._end_flags(
            outcome, over, timed_out, diverged, ended, alive_before, alive_after)

        out = self._observation_td(q, radius, physics_reset=diverged)
        out["outcome"] = outcome[:, None]
        out.update({"done": done[:, None], "terminated": terminated[:, None], "truncated": truncated[:, None]})
        for team in TEAMS:
            sl = self._team_agents[team]
            out[team, "reward"] = rewards[team][..., None].to(torch.float32)
            for name, value in terms[team].items():
                out[reward_term_key(team, name)] = value[..., None].to(torch.float32)
            out[team, "terminated"] = agent_term[:, sl, None]
            out[team, "done"] = (agent_term[:, sl] | (diverged | cut | ended)[:, None])[..., None]
        return self._hand_out(out)

    # ------------------------------------------------------------------ step pieces
    def _simulate(self, ctrl: torch.Tensor, ended: torch.Tensor) -> torch.Tensor:
        """One control step of physics for the worlds still playing; the worlds that diverged (or
        overflowed the simulator's buffers) keep their pre-step state and are returned."""
        expected_time = self.sim.state_t[:, 0] + self.cfg.physics.substeps * self.cfg.physics.timestep
        self.sim.set_control(ctrl)
        self.sim.advance()
        diverged = (self._diverged(self.sim.next_state_t, expected_time) | self.sim.overflow()) & ~ended
        self.sim.commit(~diverged & ~ended)  # diverged worlds keep their pre-step state ...
        if diverged.any():
            self.physics_resets_total += int(diverged.sum())
            corrupt = diverged & ~torch.isfinite(self.sim.state_t).all(1)
            self._reset_worlds(corrupt)  # ... unless that was not finite either (a corrupted input)
        return diverged

    def _end_flags(self, outcome, over, timed_out, diverged, ended, alive_before, alive_after):
        """(outcome, terminated, truncated, per-agent terminated, done, cut by time) of this step;
        the worlds that end now record them, the ones that had ended report theirs again."""
        arena = self.cfg.arena
        # Running out of time bootstraps the value when arena.timeout is "truncated" (the authors'
        # runs), for every agent still in play before this step.
        cut = timed_out & (arena.timeout == "truncated")
        terminated = over & ~cut
        truncated = (diverged & ~over) | cut
        agent_term = torch.where(cut[:, None], ~alive_before, ~alive_after | over[:, None])
        # Worlds that had ended report their final flags again, with zero rewards.
        outcome = torch.where(ended, self.final_flags[:, 0], outcome)
        terminated = torch.where(ended, self.final_flags[:, 1].bool(), terminated)
        truncated = torch.where(ended, self.final_flags[:, 2].bool(), truncated)
        agent_term = torch.where(ended[:, None], self.final_agent_term, agent_term)
        done = over | diverged | ended
        newly = done & ~ended
        self.ended |= done
        self.final_flags[newly] = torch.stack([outcome, terminated.long(), truncated.long(),
                                               diverged.long()], 1)[newly]
        self.final_agent_term[newly] = agent_term[newly]
        return outcome, terminated, truncated, agent_term, done, cut

    def _diverged(self, state: torch.Tensor, expected_time: torch.Tensor) -> torch.Tensor:
        """[B] worlds whose physics blew up: non-finite, too fast, or reset by MuJoCo itself."""
        qvel = state[:, self._qvel_idx]
        bad = ~torch.isfinite(state).all(1) | (qvel.abs().amax(1) > self.cfg.physics.max_qvel)
        return bad | ((state[:, 0] - expected_time).abs() > 0.5 * self.cfg.physics.timestep)

    def _eliminate(self, out_now: torch.Tensor) -> None:
        """Freeze what others observe of the newly eliminated agents, then park their bodies."""
        state = self.sim.state_t
        newly = out_now.gather(1, self._state_owner.clamp_min(0).expand(self.num_envs, -1)) & self._agent_state
        self.frozen_state = torch.where(newly, state, self.frozen_state)
        park_q = out_now.gather(1, self._qpos_owner.expand(self.num_envs, -1))
        park_v = out_now.gather(1, self._qvel_owner.expand(self.num_envs, -1))
        state[:, self._qpos_idx] = torch.where(park_q, self._park_qpos, state[:, self._qpos_idx])
        state[:, self._qvel_idx] = torch.where(park_v, 0.0, state[:, self._qvel_idx])

    def _rewards(self, q: Quantities, alive_before: torch.Tensor, finished: torch.Tensor):
        torque = self.sim.sensordata_t[:, :, self._torque_sensor].mean(1)  # [B, nu] averaged over substeps
        rewards, terms = {}, {}
        for team in TEAMS:
            sl = self._team_agents[team]
            opp = self._team_agents["bugs" if team == "ants" else "ants"]
            jsl, nj = self._team_joints[team]
            n = self.team_sizes[team]
            _, r_win, spread = self.reward_params[team]
            frame = TeamFrame(xy=q.xy[:, sl], prev_xy=self.prev_xy[:, sl], quat=q.quat[:, sl],
                              joint_pos=q.joint_pos[:, jsl].reshape(-1, n, nj),
                              torque=torque[:, jsl].reshape(-1, n, nj), opp_xy=q.xy[:, opp],
                              opp_alive=alive_before[:, opp], rank=self.rank[:, sl], finished=finished[:, sl],
                              n_total=self.num_agents, r_win=r_win, rank_spread=spread,
                              limit_tolerance=self.cfg.arena.joint_limit_tolerance)
            live = alive_before[:, sl]  # agents already out (or in a respawned world) earn nothing
            team_terms = {k: torch.where(live, v, 0.0) for k, v in compute_terms(frame, self.reward_scales[team]).items()}
            terms[team] = team_terms
            rewards[team] = (sum(team_terms.values()) if team_terms
                             else torch.zeros(live.shape, dtype=torch.float64, device=live.device))
        return rewards, terms

    def _observation_td(self, q: Quantities, radius: torch.Tensor, physics_reset: torch.Tensor) -> TensorDict:
        return observation_td(self.obs_builder.observe(q, radius), self.step_count, physics_reset, self.alive,
                              self.rank, self._team_agents, self.reward_scales)

    # ------------------------------------------------------------------ multi-agent conventions
    @property
    def group_map(self) -> dict[str, list[str]]:
        """TorchRL's group map: {"ants": ["ants_0", ...], "bugs": ["bugs_0", ...]}; each group is
        the sub-tensordict of that name, its agents along its last batch dimension."""
        return {t: [f"{t}_{i}" for i in range(self.team_sizes[t])] for t in TEAMS}

    @property
    def agent_names(self) -> list[str]:
        return [a for agents in self.group_map.values() for a in agents]

    def render(self, mode: str = "rgb_array", env_index: int = 0, width: int = 480, height: int = 360) -> np.ndarray:
        """The current state of world `env_index` (default 0) as an [H, W, 3] uint8 frame (offscreen,
        e.g. MUJOCO_GL=egl), drawn by eama.envs.render.ArenaRenderer (kept until `close`)."""
        if mode != "rgb_array":
            raise ValueError(f"render mode {mode!r} is not supported; only 'rgb_array'")
        r = getattr(self, "_renderer", None)
        if r is None or (r.width, r.height) != (width, height):
            from eama.envs.render import ArenaRenderer

            if r is not None:
                r.close()
            r = self._renderer = ArenaRenderer(self, width=width, height=height)
        return r.render(env_index)

    def close(self, *, raise_if_closed: bool = True) -> None:
        r = self.__dict__.pop("_renderer", None)
        if r is not None:
            r.close()
        self.sim.close()
        super().close(raise_if_closed=raise_if_closed)
