"""Arena profiles: the authors' task (bodies, actuation, rewards, episode rules, reset) against hand
computations from the public files' numbers, and the rules both profiles share."""
import math

import mujoco
import numpy as np
import pytest
import torch

from eama.envs import PROFILES, make_env
from eama.envs.profiles import get_profile
from eama.envs.specs import reward_terms
from eama.envs.world import agent_spec
from tests.envtools import ant_servo_forces, place, step


# ---------------------------------------------------------------------------- bodies
def _capsule(length, r):
    return math.pi * r * r * length + 4.0 / 3.0 * math.pi * r ** 3


def _public_bug_mass():
    """temp.xml at commit 320f700, by hand: torso sphere r 0.375; four diagonal legs of three
    capsules (0.27, 0.3225) r 0.08, (0.27, 0.3225) r 0.08, (0.486, 0.5805) r 0.12; two legs along x
    of 0.3 and 0.4125 at r 0.08 and 0.825 at r 0.12; density 2.34."""
    diag = 2 * _capsule(math.hypot(0.27, 0.3225), 0.08) + _capsule(math.hypot(0.486, 0.5805), 0.12)
    mid = _capsule(0.3, 0.08) + _capsule(0.4125, 0.08) + _capsule(0.825, 0.12)
    return 2.34 * (4.0 / 3.0 * math.pi * 0.375 ** 3 + 4 * diag + 2 * mid)


def _public_ant_mass():
    """nv_ant.xml: torso sphere r 0.25, four legs of capsules 0.2*sqrt2 (aux), 0.2*sqrt2, 0.4*sqrt2, r 0.08; density 5."""
    leg = 2 * _capsule(0.2 * math.sqrt(2), 0.08) + _capsule(0.4 * math.sqrt(2), 0.08)
    return 5.0 * (4.0 / 3.0 * math.pi * 0.25 ** 3 + 4 * leg)


def _one_agent(cfg):
    model = agent_spec(cfg).compile()
    return model, mujoco.MjData(model)


def _reach(model, data):
    """Largest planar distance from the torso centre to a foot capsule's far end, all joints at 0."""
    data.qpos[:] = 0
    data.qpos[3] = 1.0
    mujoco.mj_forward(model, data)
    best = 0.0
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE and model.geom(g).name.endswith("ankle"):
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2] * model.geom_size[g, 1]
            for end in (data.geom_xpos[g] + axis, data.geom_xpos[g] - axis):
                best = max(best, float(np.linalg.norm(end[:2] - data.xpos[1, :2])))
    return best


def test_authors_bodies_match_the_public_assets():
    prof = get_profile("authors")
    bug_model, bug_data = _one_agent(prof.make("bug"))
    ant_model, ant_data = _one_agent(prof.make("ant"))
    assert bug_model.body_subtreemass[1] == pytest.approx(_public_bug_mass(), rel=0.01)
    assert bug_model.body_subtreemass[1] == pytest.approx(1.40, abs=0.01)
    assert ant_model.body_subtreemass[1] == pytest.approx(_public_ant_mass(), rel=0.01)
    # Leg reach: the diagonal legs' summed segment offsets (public fromto values).
    assert _reach(bug_model, bug_data) == pytest.approx(math.hypot(0.27 + 0.27 + 0.486, 0.3225 + 0.3225 + 0.5805), rel=0.01)
    assert _reach(ant_model, ant_data) == pytest.approx(0.8 * math.sqrt(2), rel=0.01)
    deg = np.degrees
    bug_ranges = deg(bug_model.jnt_range[1:])
    assert np.allclose(bug_ranges[0::2], [-30, 30], atol=0.01)  # hips
    assert np.allclose(np.sort(np.abs(bug_ranges[1::2]), axis=1), [30, 70], atol=0.01)  # ankles, some mirrored
    ant_ranges = deg(ant_model.jnt_range[1:])
    assert np.allclose(ant_ranges[0::2], [-40, 40], atol=0.01)
    assert np.allclose(ant_ranges[1::2], [[30, 100], [-100, -30], [-100, -30], [30, 100]], atol=0.01)
    # 4 diagonal bug legs at +-50 / +-130 degrees and 2 along +-x.
    hips = [bug_model.joint(f"hip_{k}").id for k in range(6)]
    angles = sorted(round(deg(math.atan2(*bug_model.body_pos[bug_model.jnt_bodyid[h]][[1, 0]]))) for h in hips)
    assert angles == [-130, -50, 0, 50, 130, 180]


def test_authors_servo_is_the_public_pd_drive_unbounded():
    # Revision 1 drives the public targets as they are, past the joints' ranges; revision 2 saturates
    # them there (tests/test_env_limits.py).
    env = make_env("2a1b", num_envs=1, seed=0, revision=1)
    m = env.world.model
    assert not m.actuator_forcelimited.any()  # no force cap (docs/environment.md: effort unset)
    assert np.allclose(m.actuator_gainprm[:, 0], 85.0) and np.allclose(m.actuator_biasprm[:, 2], -2.0)
    assert np.allclose(m.dof_damping[6:14], 0.0)  # the drive's damping replaces the MJCF's
    # One forward pass with a hand-picked joint state: force = 85 (target - q) - 2 qdot, target = action [rad].
    action = np.linspace(-0.9, 0.9, 8)
    force, q, _ = ant_servo_forces(env, action, joint_vel=0.3)
    assert np.allclose(force, 85.0 * (action - q) - 2.0 * 0.3)
    # Through the env: an action of 0.5 is a target of 0.5 rad, of 3 is clipped to 1 rad.
    td = env.action_spec.zero()
    td["ants", "action"][:] = 0.5
    td["ants", "action"][0, 0, 1] = 3.0
    env.step(td)
    expect = torch.full((8,), 0.5, dtype=torch.float64)
    expect[1] = 1.0
    assert torch.allclose(env.sim.ctrl_t[0, 0, :8], expect)


def test_bad_agent_settings_are_clear_errors():
    for key, value, msg in [("ant__kp", float("nan"), "ant.kp must be a finite number > 0"),
                            ("ant__kv", -100.0, "ant.kv must be a finite number >= 0"),
                            ("bug__max_torque", float("nan"), "bug.max_torque must be a number > 0"),
                            ("bug__max_torque", -1.0, "bug.max_torque must be a number > 0"),
                            ("ant__spawn_height", float("nan"), "ant.spawn_height must be a finite number > 0"),
                            ("ant__joint_noise", 100.0, "ant.joint_noise must be <= 1 rad"),
                            ("bug__termination_height", float("nan"), "bug.termination_height must be a finite"),
                            ("ant__target", "degrees", "ant.target must be one of"),
                            ("ant__xml", "nope.xml", "ant.xml must name a file"),
                            ("arena__end_early", 1000, "arena.end_early must be an integer in"),
                            ("arena__timeout", "later", "arena.timeout must be one of")]:
        with pytest.raises(ValueError, match=msg):
            make_env("2a1b", **{key: value})
    with pytest.raises(ValueError, match=r"unknown arena profile 'isaac'; expected one of \['authors', 'paper'\]"):
        make_env("2a1b", profile="isaac")
    make_env("2a1b", ant__max_torque=math.inf, profile="paper")  # inf is "unbounded", a valid choice


# ---------------------------------------------------------------------------- rewards
def _authors(preset, **kw):
    return make_env("2a1b", num_envs=1, seed=0, ants_reward=preset, bugs_reward=preset, **kw)


def test_authors_stage1_is_squared_distance_progress():
    env = _authors("stage1")
    env.reset()
    place(env, 0, 0, 2.0, 1.0)
    place(env, 0, 1, -3.0, 0.5)
    place(env, 0, 2, 0.5, -2.5)
    env.prev_xy[0] = torch.tensor([[2.5, 1.0], [-3.0, 1.5], [0.5, -2.5]], dtype=torch.float64)
    env.sim.state_t[0, env.world.qvel_offset:] = 0
    nxt = step(env)
    after = env.sim.state_t[0, env.obs_builder.root_pos[:, :2]]
    prev = torch.tensor([[2.5, 1.0], [-3.0, 1.5], [0.5, -2.5]], dtype=torch.float64)
    expect = 10.0 * (prev.pow(2).sum(-1) - after.pow(2).sum(-1))
    got = torch.cat([nxt["ants", "reward"][0, :, 0], nxt["bugs", "reward"][0, :, 0]]).double()
    assert torch.allclose(got, expect, atol=1e-4)
    assert set(env.reward_scales["ants"]) == {"center_progress_sq"}


def test_authors_composite_terms_by_hand():
    env = _authors("composite")
    assert env.reward_scales["ants"] == {"center": 0.2, "torque": -0.000025, "motion": 1.0,
                                         "joint_upper_limit": -0.1, "rank": 1.0}
    env.reset()
    nxt = step(env)
    terms = reward_terms(nxt, "ants")
    xy = env.sim.state_t[0, env.obs_builder.root_pos[:2, :2]]
    assert torch.allclose(terms["center"][0, :, 0].double(), 0.2 * torch.exp(-xy.norm(dim=-1)), atol=1e-6)
    tau = env.sim.sensordata_t[0, :, :16].mean(0)[:16].reshape(2, 8)
    assert torch.allclose(terms["torque"][0, :, 0].double(), -0.000025 * tau.pow(2).sum(-1), rtol=1e-4)
    assert torch.allclose(terms["motion"][0, :, 0].double(), torch.exp(-tau.abs().sum(-1)), atol=1e-6)
    scaled = nxt["ants", "observation"][0, :, 13:21]
    assert torch.allclose(terms["joint_upper_limit"][0, :, 0], -0.1 * (scaled > 0.99).sum(-1).float())


def test_authors_rank_reward_is_2000_minus_k_minus_1_times_4000_over_n():
    env = _authors("composite", arena__episode_steps=50)
    env.reset()
    place(env, 0, 0, 0.2, 0.0)
    place(env, 0, 1, -0.2, 0.3)
    place(env, 0, 2, 10.0, 0.0)  # the bug starts outside: out first, alone, rank 3
    nxt = step(env)
    N = 3
    assert nxt["outcome"].item() == 1
    assert nxt["bugs", "info", "reward_rank"].item() == pytest.approx(2000 - (3 - 1) * 4000 / N)
    assert torch.allclose(nxt["ants", "info", "reward_rank"][0, :, 0], torch.tensor([2000.0, 2000.0]))


@pytest.mark.parametrize("yaw", [0.0, 1.0, 2.5, -3.0])
def test_upside_down_term_fires_only_for_an_inverted_torso(yaw):
    env = _authors("composite", ants_reward__scales={"upside_down": -10.0})
    from eama.envs.rewards import upside_down

    def flag(tilt):  # rotate about the body x axis by `tilt` after the heading `yaw`
        qy = torch.tensor([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)], dtype=torch.float64)
        qt = torch.tensor([math.cos(tilt / 2), math.sin(tilt / 2), 0, 0], dtype=torch.float64)
        w1, x1, y1, z1 = qy
        w2, x2, y2, z2 = qt
        q = torch.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                         w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
        from types import SimpleNamespace
        return float(upside_down(SimpleNamespace(quat=q[None, None], xy=torch.zeros(1, 1, 2, dtype=torch.float64))))

    assert flag(0.0) == 0.0 and flag(math.radians(120)) == 0.0 and flag(math.radians(145)) == 0.0
    assert flag(math.pi) == 1.0 and flag(math.radians(160)) == 1.0 and flag(-math.radians(170)) == 1.0
    # And in the arena: an upright ant at this heading is not flagged, an upside-down one is.
    env.reset()
    place(env, 0, 0, 0.5, 0.0, yaw=yaw)
    s = env.sim.state_t[0]
    a1 = env.world.agents[1]
    s[env.world.qpos_offset + a1.qpos[2:7]] = torch.tensor([0.4, 0.0, 1.0, 0.0, 0.0], dtype=torch.float64)
    nxt = step(env)
    assert nxt["ants", "info", "reward_upside_down"][0, :, 0].tolist() == [0.0, -10.0]


# ---------------------------------------------------------------------------- episode rules
def test_authors_time_runs_out_at_t_minus_1_bootstrapped():
    env = make_env("2a1b", num_envs=2, seed=0, arena__episode_steps=6, ants_reward="composite",
                   bugs_reward="composite")
    env.reset()
    for b in range(2):
        for g, (x, y) in enumerate([(0.001, 0.0), (-0.3, 0.4), (0.0, -0.4)]):
            place(env, b, g, x, y)
    for t in range(5):
        nxt = step(env)
        if t < 4:
            assert not nxt["done"].any()
    # Step 5 = T - 1: time is up; R(5) = 0.75 m still eliminates, but everybody is inside it.
    assert nxt["episode_step"][:, 0].tolist() == [5, 5]
    assert nxt["done"].all() and nxt["truncated"].all() and not nxt["terminated"].any()
    assert nxt["ants", "done"].all() and not nxt["ants", "terminated"].any()  # the value is bootstrapped
    assert nxt["outcome"][:, 0].tolist() == [3, 3]
    assert (nxt["ants", "info", "rank"] == 1).all() and (nxt["ants", "info", "reward_rank"] == 2000).all()


def test_authors_last_step_ring_eliminates_and_ranks_the_crowd_last():
    env = make_env("2a1b", num_envs=1, seed=0, arena__episode_steps=4, ants_reward="composite",
                   bugs_reward="composite")
    env.reset()
    for g, (x, y) in enumerate([(0.3, 0.0), (-1.5, 0.0), (0.0, -1.4)]):
        place(env, 0, g, x, y)
    nxt = [step(env) for _ in range(3)][-1]  # step 3 = T - 1, R(3) = 1.125 m
    # Ant1 and the bug are outside R(3) on the last step: both out, sharing rank 3 (3 alive before).
    assert nxt["ants", "info", "rank"][0, :, 0].tolist() == [1, 3] and nxt["bugs", "info", "rank"].item() == 3
    assert nxt["outcome"].item() == 1 and nxt["truncated"].item() and not nxt["terminated"].item()
    assert nxt["bugs", "info", "reward_rank"].item() == pytest.approx(2000 - 2 * 4000 / 3)
    assert nxt["ants", "info", "reward_rank"][0, :, 0].tolist() == pytest.approx([2000, 2000 - 2 * 4000 / 3])


@pytest.mark.parametrize("profile", list(PROFILES))
def test_a_finished_world_stays_finished_until_reset(profile):
    env = make_env("2a1b", num_envs=2, seed=0, arena__episode_steps=5, profile=profile,
                   ants_reward="composite", bugs_reward="composite")
    env.reset()
    for g, (x, y) in enumerate([(0.2, 0.0), (-0.3, 0.3), (0.0, -0.3)]):
        place(env, 0, g, x, y)
        place(env, 1, g, x, y)
    place(env, 1, 2, 8.0, 0.0)  # world 1: the bug starts outside, the ants win at once
    outs = [step(env) for _ in range(8)]
    end = env.cfg.arena.last_step
    assert outs[0]["outcome"][1].item() == 1 and outs[0]["done"][1].item()
    first0 = next(i for i, o in enumerate(outs) if o["done"][0].item())
    assert first0 == end - 1
    for i, o in enumerate(outs):
        for b, first in ((0, first0), (1, 0)):
            if i > first:  # stepped again without a reset: nothing changes, nothing is paid
                assert o["outcome"][b].item() == outs[first]["outcome"][b].item()
                assert o["done"][b].item() and o["terminated"][b].item() == outs[first]["terminated"][b].item()
                assert o["episode_step"][b].item() == outs[first]["episode_step"][b].item()
                for team in ("ants", "bugs"):
                    assert (o[team, "reward"][b] == 0).all()
                    assert torch.equal(o[team, "observation"][b], outs[first][team, "observation"][b])
    # A reset of world 1 alone starts it afresh; world 0 stays finished.
    env.reset(env.full_done_spec.zero().update({"_reset": torch.tensor([[False], [True]])}))
    assert env.step_count.tolist() == [outs[first0]["episode_step"][0].item(), 0]
    nxt = step(env)
    assert not nxt["done"][1].item() and nxt["done"][0].item()


def test_authors_reset_spawns_as_the_public_reset():
    env = make_env("3a2b", num_envs=512, seed=2)
    td = env.reset()
    R0, A = 4.5, 5
    s = env.sim.state_t
    xy = s[:, env.obs_builder.root_pos[:, :2]]
    # Equal angles theta_i = phi + 2 pi i / A with a random phase, and per-axis radii in
    # [R0 - 2, R0 - 1]: x_i = r_x cos theta_i, y_i = r_y sin theta_i. Search phi on a fine grid.
    phi = torch.linspace(0, 2 * math.pi, 7201, dtype=torch.float64)[:, None, None]
    theta = phi + 2 * math.pi * torch.arange(A, dtype=torch.float64) / A  # [P, 1, A]
    c, sn = torch.cos(theta), torch.sin(theta)
    rx, ry = xy[None, ..., 0] / c, xy[None, ..., 1] / sn  # [P, B, A]

    def bad(r, trig):  # distance outside [R0 - 2, R0 - 1], ignoring near-zero cos/sin
        out = (R0 - 2 - r).clamp_min(0) + (r - (R0 - 1)).clamp_min(0)
        return torch.where(trig.abs() > 0.2, out, 0.0).amax(-1)

    fit = torch.maximum(bad(rx, c), bad(ry, sn))  # [P, B]
    best = fit.argmin(0)
    assert fit.min(0).values.max() < 0.01  # every world has such a phase
    rxb = rx[best, torch.arange(512)]
    ryb = ry[best, torch.arange(512)]
    cb, sb = c[best, 0], sn[best, 0]
    both = (cb.abs() > 0.5) & (sb.abs() > 0.5)
    corr = torch.corrcoef(torch.stack([rxb[both], ryb[both]]))[0, 1]
    assert abs(float(corr)) < 0.15  # the two radii are drawn independently
    assert torch.allclose(s[:, env.obs_builder.root_pos[:, 2]], torch.tensor(1.0, dtype=torch.float64))
    # Joints: 0 clamped to the range, + U(-0.2, 0.2), clamped again; velocities U(-0.1, 0.1).
    joints = s[:, env.obs_builder.joint_qpos]
    lo, hi = env._joint_lo, env._joint_hi
    zero = torch.clamp(torch.zeros_like(lo), lo, hi)
    dev = joints - zero
    assert (dev.abs() <= 0.2 + 1e-9).all() and dev.abs().max() > 0.19
    assert ((joints >= lo - 1e-9) & (joints <= hi + 1e-9)).all()
    vel = s[:, env.obs_builder.joint_qvel]
    assert vel.abs().max() <= 0.1 and vel.abs().max() > 0.09
    assert td["ants", "observation"].shape == (512, 3, 156)


def test_authors_stage2_is_the_chase_of_the_first_alive_opponent_by_hand():
    env = _authors("stage2")
    env.reset()
    for g, (x, y) in enumerate([(1.0, 0.0), (-1.0, 0.5), (2.5, 1.0)]):
        place(env, 0, g, x, y)
    env.prev_xy[0] = torch.tensor([[0.5, 0.0], [-0.5, 0.5], [2.5, 2.0]], dtype=torch.float64)
    prev = env.prev_xy[0].clone()
    nxt = step(env)
    xy = env.sim.state_t[0, env.obs_builder.root_pos[:, :2]]
    # ants chase the bug (the only opponent), the bug chases Ant0 (the first alive ant)
    expect = [10.0 * max(0.0, float((xy[2] - prev[i]) @ (xy[i] - prev[i]))) for i in (0, 1)]
    expect.append(10.0 * max(0.0, float((xy[0] - prev[2]) @ (xy[2] - prev[2]))))
    got = nxt["ants", "reward"][0, :, 0].tolist() + nxt["bugs", "reward"][0, :, 0].tolist()
    assert got == pytest.approx(expect, abs=1e-4)
    assert expect[0] > 1.0 and expect[1] == 0.0  # Ant0 moved 0.5 m towards the bug; Ant1 moved away
