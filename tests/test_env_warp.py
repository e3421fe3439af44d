"""physics.backend=warp: the arena stepped by MuJoCo Warp (on Warp's CPU device here) against the C backend
and against the arena's rules.

Every test uses the 3a2b world (both profiles share its kernels), so one process compiles MJWarp's
kernels once: 40-90 s cold on 2 cores, a few seconds from Warp's kernel cache (~/.cache/warp, or
WARP_CACHE_PATH), which persists between runs."""
import math

import mujoco
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

pytest.importorskip("mujoco_warp", reason="physics.backend=warp needs the gpu extra: pip install -c constraints.txt -e '.[gpu]'")

from eama.envs import (  # noqa: E402
    OUTCOME_ANTS,
    OUTCOME_ONGOING,
    make_env,
    warp_sim,  # noqa: E402
)
from tests.envtools import place, step  # noqa: E402

# Parity bound on qpos over the first 5 control steps (50 physics steps of 1/600 s, authors): float32
# holds a coordinate of a few metres to ~2.4e-7, and a probe of this world measured 0.5-2.6e-6
# against C MuJoCo at 10-50 physics steps (chaotic growth only after ~100): 1e-5 leaves 4x room.
QPOS_TOL = 1e-5


def warp_env(scenario="3a2b", **kw):
    return make_env(scenario, physics__backend="warp", **kw)


def _off_limits(env, margin=0.02):
    """Joints moved `margin` rad inside their ranges: a spawn clamped exactly onto a limit switches
    that limit on or off at round-off level, a tie no two float implementations break alike."""
    jq = env.obs_builder.joint_qpos
    env.sim.state_t[:, jq] = torch.clamp(env.sim.state_t[:, jq], env._joint_lo + margin, env._joint_hi - margin)


def _actions(env, g):
    td = TensorDict({}, batch_size=[env.num_envs])
    for team in ("ants", "bugs"):
        td[team] = TensorDict({"action": torch.rand(env.action_spec[team, "action"].shape, generator=g) * 2 - 1},
                              batch_size=[env.num_envs, env.team_sizes[team]])
    return td


def test_warp_steps_like_c_over_the_first_control_steps():
    c, w = make_env("3a2b", num_envs=4, seed=3), warp_env(num_envs=4, seed=3)
    c.reset(), w.reset()
    assert torch.equal(c.sim.state_t, w.sim.state_t)  # one seed, one spawn: drawn on the CPU either way
    for env in (c, w):
        _off_limits(env)
    start = c.sim.state_t.clone()
    qo, nq = c.world.qpos_offset, c.world.model.nq
    g = torch.Generator().manual_seed(0)
    for _ in range(5):
        td = _actions(c, g)
        nc, nw = c.step(td.clone())["next"], w.step(td.clone())["next"]
        assert (w.sim.state_t[:, qo:qo + nq] - c.sim.state_t[:, qo:qo + nq]).abs().max() < QPOS_TOL
        for team in ("ants", "bugs"):
            torch.testing.assert_close(nw[team, "observation"], nc[team, "observation"], atol=1e-4, rtol=0)
            torch.testing.assert_close(nw[team, "reward"], nc[team, "reward"], atol=1e-5, rtol=1e-5)
        assert torch.equal(nw["done"], nc["done"])
    # the bound is tight against the motion it checks: the worlds moved by far more
    assert (c.sim.state_t[:, qo:qo + nq] - start[:, qo:qo + nq]).abs().max() > 1e3 * QPOS_TOL
    assert w.device == torch.device("cpu") and w.physics_resets_total == 0


def test_warp_env_passes_torchrl_spec_checks():
    check_env_specs(warp_env(num_envs=3, seed=1))


def test_warp_eliminates_ranks_ends_and_resets_like_the_rules():
    env = warp_env(num_envs=2, profile="paper")
    env.reset()
    for b in range(2):  # everyone well inside the ring and apart
        for g in range(5):
            place(env, b, g, 1.5 * math.cos(2 * math.pi * g / 5), 1.5 * math.sin(2 * math.pi * g / 5))
    place(env, 0, 0, 5.0, 0.0)  # Ant0 outside the ring (R0 = 4.5) in world 0
    nxt = step(env)
    # first out of 5 -> rank 5, rank reward r_win - (k - 1) r_win / N = 1000 - 4 * 200
    assert nxt["ants", "info", "alive"][:, :, 0].tolist() == [[False, True, True], [True, True, True]]
    assert nxt["ants", "info", "rank"][0, 0, 0].item() == 5
    assert nxt["ants", "info", "reward_rank"][0, 0, 0].item() == pytest.approx(200.0)
    assert nxt["done"][:, 0].tolist() == [False, False] and nxt["outcome"][:, 0].tolist() == [OUTCOME_ONGOING] * 2
    a0 = env.world.agents[0]
    assert env.sim.state_t[0, env.world.qpos_offset + a0.qpos[:2]].norm().item() > 30  # parked out of play
    place(env, 0, 3, 0.0, -6.0)
    place(env, 0, 4, 6.0, 0.0)  # both bugs out at once: they share rank 4 (agents alive before), ants win
    nxt = step(env)
    assert nxt["outcome"][:, 0].tolist() == [OUTCOME_ANTS, OUTCOME_ONGOING]
    assert nxt["done"][:, 0].tolist() == [True, False] and nxt["terminated"][0].item()
    assert nxt["bugs", "info", "rank"][0, :, 0].tolist() == [4, 4]
    assert nxt["ants", "info", "rank"][0, :, 0].tolist() == [5, 1, 1]
    assert nxt["bugs", "info", "reward_rank"][0, :, 0].tolist() == pytest.approx([400.0, 400.0])
    assert nxt["ants", "info", "reward_rank"][0, :, 0].tolist() == pytest.approx([0.0, 1000.0, 1000.0])
    env.reset(TensorDict({"_reset": torch.tensor([[True], [False]])}, batch_size=[2]))  # world 0 only
    assert env.step_count.tolist() == [0, 2] and env.alive[0].all() and env.rank[0].eq(0).all()


def _rows(env) -> list[int]:
    """Constraint rows C MuJoCo makes in each world's current state (mj_forward): an independent count."""
    m, d, rows = env.world.model, mujoco.MjData(env.world.model), []
    for b in range(env.num_envs):
        mujoco.mj_setState(m, d, env.sim.state_t[b].numpy(), mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(m, d)
        rows.append(int(d.nefc))
    return rows


def _floor_and_air(env):
    """World 0: every agent lying on the floor (contacts); world 1: in the air, joints mid-range (no rows)."""
    for g in range(5):
        xy = (1.5 * math.cos(2 * math.pi * g / 5), 1.5 * math.sin(2 * math.pi * g / 5))
        place(env, 0, g, *xy, z=0.15)
        place(env, 1, g, *xy, z=3.0)
    jq = env.obs_builder.joint_qpos
    env.sim.state_t[1, jq] = 0.5 * (env._joint_lo + env._joint_hi)


def test_a_buffer_overflow_is_a_counted_physics_reset(monkeypatch):
    monkeypatch.setattr(warp_sim, "ROWS_PER_AGENT", 1)  # njmax 5 rows per world: far fewer than lying agents need
    env = warp_env(num_envs=2, profile="paper")
    env.reset()
    _floor_and_air(env)
    rows = _rows(env)
    assert rows[0] > 5 and rows[1] == 0  # C MuJoCo's count: world 0 overflows 5 rows, world 1 needs none
    pre = env.sim.state_t.clone()
    nxt = step(env)
    assert nxt["physics_reset"][:, 0].tolist() == [True, False]
    assert nxt["truncated"][:, 0].tolist() == [True, False] and nxt["done"][:, 0].tolist() == [True, False]
    assert (nxt["ants", "reward"][0] == 0).all() and (nxt["bugs", "reward"][0] == 0).all()
    assert torch.equal(env.sim.state_t[0], pre[0])  # the overflowed world keeps its pre-step state
    assert not torch.equal(env.sim.state_t[1], pre[1])
    assert env.physics_resets_total == 1
    # the same placement with the chosen sizes steps without a reset
    monkeypatch.undo()
    env = warp_env(num_envs=2, profile="paper")
    env.reset()
    _floor_and_air(env)
    assert step(env)["physics_reset"][:, 0].tolist() == [False, False] and env.physics_resets_total == 0


def test_graph_replay_equals_eager_stepping():
    env = warp_env(num_envs=3, seed=5)
    env.reset()
    eager = warp_sim.WarpSimulator(env.world, 3, env.cfg.physics.substeps, graph=False)
    assert env.sim._graph is not None and eager._graph is None
    eager.state_t.copy_(env.sim.state_t)
    start = env.sim.state_t.clone()
    g = torch.Generator().manual_seed(1)
    for _ in range(4):
        ctrl = env._ctrl_lo + (torch.rand(3, env.world.model.nu, generator=g, dtype=torch.float64)) * env._ctrl_span
        for sim in (env.sim, eager):
            sim.set_control(ctrl)
            sim.step()
        assert torch.equal(env.sim.state_t, eager.state_t) and torch.equal(env.sim.sensordata_t, eager.sensordata_t)
    assert (env.sim.state_t - start).abs().max() > 1e-2  # the replays did step the worlds


def test_the_step_path_makes_no_host_copies(monkeypatch):
    """On a GPU a host copy per step would cost a transfer and a sync: the warp path makes none."""
    env = warp_env(num_envs=2, seed=2)
    g = torch.Generator().manual_seed(2)
    td = env.reset()

    def refuse(*_args, **_kw):
        raise AssertionError("a host copy (.numpy() / .cpu()) in the warp backend's step path")

    monkeypatch.setattr(torch.Tensor, "numpy", refuse)
    monkeypatch.setattr(torch.Tensor, "cpu", refuse)
    for _ in range(3):
        td.update(_actions(env, g))
        td, td_next = env.step_and_maybe_reset(td)
        td = td_next
    assert td["episode_step"][:, 0].tolist() == [3, 3]


def test_smoke_training_on_the_warp_backend(tmp_path, monkeypatch):
    from eama.storage.checkpoint import load_checkpoint
    from eama.training.experiment import Experiment
    from tests.conftest import SMALL_MODELS

    built = []
    init = warp_sim.WarpSimulator.__init__

    def spy(self, world, num_envs, *args, **kw):
        built.append(num_envs)
        init(self, world, num_envs, *args, **kw)

    monkeypatch.setattr(warp_sim.WarpSimulator, "__init__", spy)
    exp = Experiment.from_overrides(["experiment=smoke", "scenario=3a2b", f"run_dir={tmp_path / 'run'}", *SMALL_MODELS,
                                     "+env.physics.backend=warp", "device=cpu"])
    summary = exp.run()
    assert [p["name"] for p in summary["phases"]] == ["stage1", "stage2"]
    assert summary["counters"]["frames"] == 2 * 32
    assert built.count(4) == 2 and 2 in built  # one collector of 4 worlds per phase, evaluation on 2
    ck = load_checkpoint(summary["checkpoint"])
    assert ck["config"]["env"]["physics"]["backend"] == "warp"


def test_each_control_step_starts_the_solver_afresh():
    """World 0 is given world 1's state and controls after stepping a history of its own: the two then
    step bit for bit alike (the solver's warmstart is zeroed every control step, as C's rollout does;
    carried over, world 0's first step depended on its past by ~3e-6)."""
    env = warp_env(num_envs=2, seed=4)
    env.reset()
    g = torch.Generator().manual_seed(2)
    for _ in range(6):  # bodies land and press on the floor: contact rows, a warmstart that matters
        ctrl = env._ctrl_lo + torch.rand(2, env.world.model.nu, generator=g, dtype=torch.float64) * env._ctrl_span
        env.sim.set_control(ctrl)
        env.sim.step()
    env.sim.state_t[0] = env.sim.state_t[1]
    ctrl = env._ctrl_lo + torch.rand(1, env.world.model.nu, generator=g, dtype=torch.float64) * env._ctrl_span
    env.sim.set_control(ctrl.expand(2, -1).contiguous())
    env.sim.step()
    assert torch.equal(env.sim.state_t[0], env.sim.state_t[1])
