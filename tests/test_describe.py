"""Agent metrics and team balance of `eama.envs.describe` (eama.envs.measurements, eama.envs.balance) and the
scripted gaits, against hand-derived values."""
import dataclasses
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from eama.describe import main as describe_cli
from eama.envs import PROFILES, balance, describe, gaits, make_env, measurements
from eama.envs.agents import ASSETS
from eama.envs.config import EnvConfig
from eama.envs.profiles import get_profile


def default_ant():  # the hand-derived values below are the paper profile's bodies
    return get_profile("paper").make("ant")


def default_bug():
    return get_profile("paper").make("bug")

G = 9.81


def _hand_mass(xml: str, density: float) -> float:
    """Sum of geom volumes x density, from the MJCF text: spheres 4/3 pi r^3, capsules pi r^2 L + 4/3 pi r^3
    (MuJoCo does not subtract overlaps)."""
    volume = 0.0
    for geom in ET.parse(ASSETS / xml).getroot().find("worldbody").iter("geom"):
        r = float(geom.get("size").split()[0])
        if geom.get("type") == "sphere":
            volume += 4 / 3 * math.pi * r**3
        else:
            a = np.array(geom.get("fromto").split(), dtype=float)
            length = np.linalg.norm(a[3:] - a[:3])
            volume += math.pi * r**2 * length + 4 / 3 * math.pi * r**3
    return volume * density


def _hand_footprint(xml: str) -> float:
    """Planar reach of leg 0 in the standing pose: thigh + hip segment flat, foot tilted down by the
    stance ankle angle, plus the capsule radius (the torso stays level when standing)."""
    root = ET.parse(ASSETS / xml).getroot()
    seg = {g.get("name"): np.array(g.get("fromto").split(), dtype=float) for g in root.iter("geom") if g.get("fromto")}
    r = float(next(g for g in root.iter("geom") if g.get("name") == "leg0_foot").get("size"))
    lo, hi = (float(v) for v in next(j for j in root.iter("joint") if j.get("name") == "ankle_0").get("range").split())
    alpha = hi - gaits.STANCE * (hi - lo)
    length = lambda k: np.linalg.norm(seg[k][3:] - seg[k][:3])  # noqa: E731
    knee = length("leg0_thigh") + length("leg0_hip")
    return max(knee, knee + length("leg0_foot") * math.cos(alpha)) + r


@pytest.fixture(scope="module")
def metrics():
    return {"ant": measurements.agent_metrics(default_ant(), gait=False),
            "bug": measurements.agent_metrics(default_bug(), gait=False)}


@pytest.mark.parametrize("kind", ["ant", "bug"])
def test_mass_is_geom_volume_times_density(metrics, kind):
    cfg = default_ant() if kind == "ant" else default_bug()
    assert metrics[kind]["mass"] == pytest.approx(_hand_mass(cfg.xml, cfg.density), rel=1e-6)


@pytest.mark.parametrize("kind,dof", [("ant", 8), ("bug", 12)])
def test_total_torque_is_actuators_times_limit(metrics, kind, dof):
    cfg = default_ant() if kind == "ant" else default_bug()
    assert metrics[kind]["dof"] == dof
    assert metrics[kind]["total_torque"] == pytest.approx(dof * cfg.max_torque)
    stronger = dataclasses.replace(cfg, max_torque=cfg.max_torque + 2.0)
    model = measurements.single_agent_model(stronger)
    assert np.abs(model.actuator_forcerange).max(1).sum() == pytest.approx(dof * (cfg.max_torque + 2.0))


@pytest.mark.parametrize("kind", ["ant", "bug"])
def test_footprint_matches_leg_geometry(metrics, kind):
    cfg = default_ant() if kind == "ant" else default_bug()
    assert metrics[kind]["footprint"] == pytest.approx(_hand_footprint(cfg.xml), abs=0.02)


@pytest.mark.parametrize("kind", ["ant", "bug"])
def test_push_resistance_is_about_sliding_friction(metrics, kind):
    # Floor and geoms have friction 1: a braced agent slides once the push exceeds ~ mu m g.
    weight = metrics[kind]["mass"] * G
    assert 0.95 * weight <= metrics[kind]["push"] <= 1.2 * weight


def test_single_ant_column_equals_single_push(metrics):
    assert balance.group_push_resistance(1, cfg=EnvConfig(profile="paper")) == pytest.approx(
        metrics["ant"]["push"], rel=0.1)


@pytest.mark.parametrize("kind", ["ant", "bug"])
def test_authors_bodies_mass_and_unbounded_servo_torque(kind):
    cfg = get_profile("authors").make(kind)
    m = measurements.single_agent_model(cfg)
    assert m.body_subtreemass[1] == pytest.approx(_hand_mass(cfg.xml, cfg.density), rel=1e-6)
    # Unbounded kp-85 servos: per joint, 85 x the largest |target - angle|; the targets are saturated
    # at the joint's range (revision 2), so that is 85 x the range's width.
    expect = 0.0
    for j in range(m.nu):
        lo, hi = m.jnt_range[m.actuator_trnid[j, 0]]
        expect += 85.0 * (hi - lo)
    assert measurements.total_torque(m) == pytest.approx(expect)
    assert expect > 50 * m.nu  # far above the paper bodies' 6 and 15 N m caps
    # Revision 1 drove targets in [-1, 1] rad as they are, past the ranges: 85 x the largest error they allow.
    old = measurements.single_agent_model(get_profile("authors").make(kind, revision=1))
    expect_old = sum(85.0 * max(abs(1.0 - lo), abs(hi + 1.0)) for lo, hi in old.jnt_range[old.actuator_trnid[:, 0]])
    assert measurements.total_torque(old) == pytest.approx(expect_old) and expect_old > expect


def test_joint_speed_grows_with_torque():
    weak = measurements.measure_joint_speed(measurements._Rig(dataclasses.replace(default_ant(), max_torque=2.0)))
    strong = measurements.measure_joint_speed(measurements._Rig(dataclasses.replace(default_ant(), max_torque=8.0)))
    assert 0 < weak < strong


@pytest.mark.parametrize("profile", list(PROFILES))
def test_gait_targets_stay_in_joint_range_and_actions_invert_env_mapping(profile):
    env = make_env("1a1b", num_envs=1, profile=profile)
    for agent in env.world.agents:
        prefix = agent.name[:3].lower() + f"{agent.index}/"
        lay = gaits.leg_layout(env.world.model, prefix, agent.joint_range, agent.action_range)
        assert len(lay.angle) == len(agent.ctrl) // 2
        t = np.linspace(0, 2, 50)
        q = gaits.gait_targets(lay, t, np.full(50, 0.3), **gaits.GAIT_PARAMS[agent.team])
        assert (q >= lay.lo - 1e-12).all() and (q <= lay.hi + 1e-12).all()
        assert (q >= agent.joint_range[:, 0] - 1e-12).all() and (q <= agent.joint_range[:, 1] + 1e-12).all()
        a = gaits.to_action(q, lay)
        lo, hi = agent.action_range[:, 0], agent.action_range[:, 1]  # the env's own mapping
        np.testing.assert_allclose(lo + (a + 1) / 2 * (hi - lo), q, atol=1e-12)
        # Stance lowers every foot: the stance ankle angle sits at the foot-down end of its range.
        stand = gaits.standing_pose(lay)[lay.ankle]
        down_end = np.where(lay.down > 0, lay.hi[lay.ankle], lay.lo[lay.ankle])
        up_end = np.where(lay.down > 0, lay.lo[lay.ankle], lay.hi[lay.ankle])
        assert (np.abs(stand - down_end) < np.abs(stand - up_end)).all()
    # Ant leg angles are the XML diagonals (45, 135, -135, -45 degrees).
    ant = env.world.agents[0]
    lay = gaits.leg_layout(env.world.model, "ant0/", ant.joint_range, ant.action_range)
    np.testing.assert_allclose(np.degrees(lay.angle), [45, 135, -135, -45], atol=1e-6)
    # Which way an ankle bends the foot down: the paper's ants mirror by axis (all +1), the authors'
    # by range (ankles 2 and 3 at -100..-30 degrees).
    assert lay.down.tolist() == ([1, 1, 1, 1] if profile == "paper" else [1, -1, -1, 1])


@pytest.mark.parametrize("profile", list(PROFILES))
def test_chase_policy_closes_the_distance(profile):
    env = make_env("1a1b", num_envs=2, seed=3, profile=profile)
    policy = gaits.ChasePolicy(env)
    td = env.reset()
    xy = lambda: env.sim.state_t[:, env.obs_builder.root_pos[:, :2]]  # noqa: E731
    start = (xy()[:, 0] - xy()[:, 1]).norm(dim=-1)
    for _ in range(120):  # 2 s
        td = env.step(policy(td))["next"]
    end = (xy()[:, 0] - xy()[:, 1]).norm(dim=-1)
    assert (end < start - 0.8).all(), (start, end)


def test_unknown_strategy_is_rejected():
    env = make_env("1a1b", num_envs=1)
    with pytest.raises(ValueError, match="unknown strategy 'flee'"):
        gaits.ChasePolicy(env, strategies={"ants": "flee"})


def test_chart_written_and_small(tmp_path, metrics):
    out = describe.plot_figure1({"ants": metrics["ant"], "bugs": metrics["bug"]}, tmp_path / "fig1.png")
    assert out.exists() and out.stat().st_size < 300_000
    from PIL import Image

    assert Image.open(out).size == (800, 336)  # figsize 10 x 4.2 in at 80 dpi


def test_cli_rejects_bad_input_in_one_line(capsys):
    with pytest.raises(SystemExit, match=r"^eama.describe: episodes=0 must be >= 1$"):
        describe_cli(["episodes=0"])
    with pytest.raises(SystemExit, match=r"^eama.describe: unknown key 'episode'"):
        describe_cli(["episode=3"])
    with pytest.raises(SystemExit, match=r"^eama.describe: .*ant.*no_such_field"):
        describe_cli(["ant.no_such_field=3"])
    with pytest.raises(SystemExit) as help_exit:
        describe_cli(["--help"])
    assert help_exit.value.code == 0
    text = capsys.readouterr().out
    assert "episodes=16" in text and "profile=authors" in text and "<section>.<field>" in text


def test_arena_contest_counts_every_episode():
    # Short episodes (T = 150) keep it fast; every episode must end in exactly one outcome.
    r = balance.arena_contest("1a1b", episodes=3, seed=0, arena__episode_steps=150, profile="paper")
    assert r["ants"] + r["bugs"] + r["draw"] == 3
    assert 0 < r["mean_length"] <= 150


def test_push_contest_one_ant_is_pushed_back():
    # One scripted bug walks through one scripted ant (docs/agents.md): its x goes down.
    r = balance.push_contest(1, seconds=3.0, cfg=EnvConfig(profile="paper"))
    assert r["bug_dx"] < -0.3
