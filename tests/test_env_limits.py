"""Joints that hold their limits (the authors' PhysX bodies), arenas that keep their revision, and the
limit-excess measurement, against values computed by hand from the compiled model."""
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

from eama.envs import make_env, observation_layout
from eama.envs.limits import limit_excess
from eama.envs.profiles import get_profile
from eama.evaluation.play import resolve_arena
from eama.storage.checkpoint import CheckpointError, check_arena, env_overrides, load_checkpoint
from tests.envtools import ant_servo_forces

ROOT = Path(__file__).resolve().parents[1]
OLD_CHECKPOINT = ROOT / "experiments/laptop-2a1b/mat-authors-s0/checkpoints/last.pt"  # trained before revisions


def _past_limit(env) -> np.ndarray:
    """[B, J] how far each joint is past its range, as a share of its half-range (0 inside), from qpos."""
    m = env.world.model
    hinges = np.flatnonzero(m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    q = env.sim.state[:, env.world.qpos_offset + m.jnt_qposadr[hinges]]
    lo, hi = m.jnt_range[hinges, 0], m.jnt_range[hinges, 1]
    return np.maximum(np.maximum(q - hi, lo - q), 0.0) / ((hi - lo) / 2)


@pytest.mark.parametrize("revision, holds", [(2, True), (1, False)])
def test_an_unbounded_servo_pressing_past_every_limit(revision, holds):
    """Every target at +-1 rad, past most ranges (hips +-40 / +-30 deg, ankles from 30 deg), for 2 s,
    flipping every half second: revision 2 holds every joint within 5% of its half-range at every
    control step; revision 1 (soft limits, the public targets) bends them far past (the defect)."""
    env = make_env("2a1b", num_envs=2, seed=0, revision=revision)
    assert not env.world.model.actuator_forcelimited.any()  # the servo is unbounded in both
    td = env.action_spec.zero()
    worst = 0.0
    for t in range(120):
        sign = 1.0 if (t // 30) % 2 == 0 else -1.0
        for team in ("ants", "bugs"):
            td[team, "action"][:] = sign
        env.step(td)
        worst = max(worst, float(_past_limit(env).max()))
    if holds:
        assert worst < 0.05
    else:
        assert worst > 0.25


def test_revision_2_saturates_targets_at_the_range_and_stiffens_limits():
    env = make_env("2a1b", num_envs=1, seed=0)
    m = env.world.model
    assert env.cfg.revision == get_profile("authors").revision == 2
    hinge = m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
    assert np.allclose(m.jnt_solref[hinge], [2 / 600, 1.0])  # 2 x timestep, timestep 1/600 s
    assert m.opt.timestep == pytest.approx(1 / 600) and env.cfg.physics.substeps == 10  # 60 Hz control
    # The force MuJoCo applies, by hand: 85 (clip(a, range) - q) - 2 qdot, the action itself in radians.
    action = np.linspace(-0.9, 0.9, 8)
    force, q, ant = ant_servo_forces(env, action, joint_vel=0.3)
    target = np.clip(action, ant.joint_range[:, 0], ant.joint_range[:, 1])
    assert not np.allclose(target, action)  # some targets lie past their joint's range
    assert np.allclose(force, 85.0 * (target - q) - 2.0 * 0.3)
    # Actions still map to radians one to one (the saturation is MuJoCo's ctrlrange).
    assert np.allclose(ant.action_range, [[-1.0, 1.0]] * 8)
    assert np.allclose(ant.ctrl_range, ant.joint_range)


@pytest.mark.parametrize("profile", ["authors", "paper"])
@pytest.mark.parametrize("scenario", ["2a1b", "3a2b"])
def test_observed_joint_positions_stay_in_range_under_random_actions(profile, scenario):
    """The observation's own joint positions (A.7's self block, in [-1, 1] inside the range)."""
    env = make_env(scenario, num_envs=8, seed=1, profile=profile)
    m, n = env.team_sizes["ants"], env.team_sizes["bugs"]
    g = torch.Generator().manual_seed(1)
    values = {t: [] for t in ("ants", "bugs")}
    idx = {t: [e.index for e in observation_layout(m, n, t, 0) if e.name.startswith("Self joint pos")]
           for t in values}
    td = env.reset()
    for _ in range(150):
        for team in values:
            td[team, "action"] = torch.rand(env.action_spec[team, "action"].shape, generator=g) * 2 - 1
        td, _ = env.step_and_maybe_reset(td)
        alive = {t: td["next", t, "info", "alive"][..., 0] for t in values}
        td = env.step_mdp(td)
        for team in values:
            v = td[team, "observation"][..., idx[team]].abs().amax(-1)  # [B, agents]: the worst joint
            values[team].append(v[alive[team]])
    for team, vs in values.items():
        v = torch.cat(vs)
        assert v.numel() > 500
        assert float(v.max()) <= 1.10, team
        assert float((v > 1.05).double().mean()) <= 0.001, team


def test_the_measurement_against_a_hand_count():
    """limit_excess on a state with one joint placed past its limit by a known angle."""
    env = make_env("2a1b", num_envs=2, seed=0)
    ant = env.world.agents[0]
    lo, hi = ant.joint_range[0]
    held = {"excess": math.radians(6.0)}  # hip_0 of ant 0 in world 0 held 6 deg past its upper limit

    def hold(td):  # zero actions: every target inside its range, the agents stand
        for team in ("ants", "bugs"):
            td[team, "action"] = torch.zeros(env.action_spec[team, "action"].shape)
        return td

    original = env.sim.advance

    def advance():
        original()
        env.sim._out_state[0, :, env.world.qpos_offset + ant.qpos[7]] = hi + held["excess"]

    env.sim.advance = advance
    r = limit_excess(env, steps=5, act=hold, penetration_every=0)
    share = held["excess"] / ((hi - lo) / 2)
    assert r["ants"]["excess_deg_max"] == pytest.approx(6.0, abs=1e-6)
    assert r["ants"]["excess_share_max"] == pytest.approx(share, rel=1e-6)
    # 5 steps x 2 worlds x 2 ants = 20 agent-steps, 5 of them past (share > 10%): 25%.
    assert r["ants"]["agent_steps"] == 20 and share > 0.10
    assert r["ants"]["past_10pct"] == pytest.approx(0.25) and r["ants"]["past_5pct"] == pytest.approx(0.25)
    assert r["bugs"]["excess_deg_max"] < 1.0 and r["bugs"]["agent_steps"] == 10


@pytest.mark.skipif(not OLD_CHECKPOINT.is_file(), reason="the committed soft-limit checkpoint is not in this tree")
def test_an_old_checkpoint_rebuilds_its_soft_limit_arena():
    ck = load_checkpoint(OLD_CHECKPOINT)
    over = env_overrides(ck)
    assert over["profile"] == "authors" and over["revision"] == 1
    env = make_env(ck["scenario"], num_envs=1, **over)
    m = env.world.model
    hinge = m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
    # Revision 1 as it ran: MuJoCo's default limit (0.02 s, 1), targets in radians to +-1, 1/240 s x 4.
    assert np.allclose(m.jnt_solref[hinge], [0.02, 1.0])
    assert np.allclose(m.actuator_ctrlrange, [-1.0, 1.0])
    assert m.opt.timestep == pytest.approx(1 / 240) and env.cfg.physics.substeps == 4
    assert env.cfg.ant.target == "radians" and env.cfg.physics.joint_limits == "mujoco"


def _with_revision(ck: dict, revision: int) -> dict:
    return {**ck, "config": {**ck["config"], "arena_revision": revision}, "_path": f"rev{revision}.pt"}


@pytest.mark.skipif(not OLD_CHECKPOINT.is_file(), reason="the committed soft-limit checkpoint is not in this tree")
def test_mixing_arena_revisions_is_a_one_line_error_naming_both():
    ck = load_checkpoint(OLD_CHECKPOINT)
    old, new = _with_revision(ck, 1), _with_revision(ck, 2)
    with pytest.raises(CheckpointError, match=r"revision: ants 1 vs bugs 2") as err:
        resolve_arena({"ants": old, "bugs": new})
    assert "\n" not in str(err.value)
    over, which = resolve_arena({"ants": old, "bugs": new}, arena="bugs")  # asked for: the bugs' arena
    assert over["revision"] == 2 and which == "bugs"
    with pytest.raises(CheckpointError, match=r"revision 1 of the 'authors' arena, this run is revision 2") as err:
        check_arena(old, "authors", 2, "teams.ants.init_from")
    assert "teams.ants.init_from='rev1.pt'" in str(err.value) and "\n" not in str(err.value)
    check_arena(old, "authors", 1, "teams.ants.init_from")  # the same arena: fine


def test_unknown_revisions_and_limit_settings_name_the_choices():
    with pytest.raises(ValueError, match=r"unknown arena revision 3 of profile 'authors'; expected one of \[1, 2\]"):
        make_env("2a1b", revision=3)
    with pytest.raises(ValueError, match=r"physics.joint_limits must be one of \('mujoco', 'stiff'\), got 'hard'"):
        make_env("2a1b", physics__joint_limits="hard")
    with pytest.raises(ValueError, match=r"ant.target must be one of \('joint_range', 'radians', 'radians_saturated'\)"):
        make_env("2a1b", ant__target="clipped")
