"""TorchRL interface: specs, collectors across episode boundaries, bad inputs, physics faults."""
import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs.utils import check_env_specs

from eama.envs import PROFILES, make_env, parse_scenario


@pytest.mark.parametrize("profile", list(PROFILES))
@pytest.mark.parametrize("scenario", ["2a1b", "3a1b", "3a2b", "4a3b"])
def test_check_env_specs(scenario, profile):
    m, n = parse_scenario(scenario)
    env = make_env(scenario, num_envs=3, profile=profile)
    check_env_specs(env)
    assert env.action_spec["ants", "action"].shape == (3, m, 8)
    assert env.action_spec["bugs", "action"].shape == (3, n, 12)
    assert env.full_done_spec["ants", "terminated"].shape == (3, m, 1)


@pytest.mark.parametrize("profile", list(PROFILES))
def test_collector_resets_only_finished_envs(profile):
    env = make_env("2a1b", num_envs=4, arena__episode_steps=12, seed=0, profile=profile)
    collector = Collector(env, policy=None, frames_per_batch=4 * 25, total_frames=4 * 50,
                          auto_register_policy_transforms=False)
    batches = [b.clone() for b in collector]
    collector.shutdown()
    data = torch.cat(batches, dim=1)  # [4, 50]: contiguous in time across the two batches
    step_now = data["episode_step"][..., 0]
    step_next = data["next", "episode_step"][..., 0]
    done = data["next", "done"][..., 0]
    assert torch.equal(step_next, step_now + 1)
    # The step after a done starts a fresh episode, and only then.
    assert torch.equal(step_now[:, 1:] == 0, done[:, :-1])
    assert done.sum() >= 4  # every env finished at least one episode (T = 12)
    last = env.cfg.arena.last_step  # 12 (paper) or 11 (authors: time runs out at T - 1)
    assert (step_now <= last - 1).all() and (step_next <= last).all()


@pytest.mark.parametrize("bad", ["0a1b", "2a0b", "abc", "2v1"])
def test_invalid_scenario(bad):
    with pytest.raises(ValueError, match="scenario"):
        make_env(bad)


def test_invalid_num_envs_and_override():
    with pytest.raises(ValueError, match="num_envs"):
        make_env("2a1b", num_envs=0)
    with pytest.raises(ValueError, match="no field 'radiuss'"):
        make_env("2a1b", arena__radiuss=3.0)


@pytest.mark.parametrize("override, message", [
    ({"physics__max_qvel": -1.0}, "physics.max_qvel must be a finite number > 0"),
    ({"physics__nthread": 0}, "physics.nthread must be an integer >= 1"),
    ({"arena__episode_steps": 2.5}, "arena.episode_steps must be an integer >= 1"),
    ({"arena__radius": float("nan")}, "arena.radius must be a finite number > 0"),
    ({"arena__spawn_margin": (2.0, 1.0)}, "arena.spawn_margin must be"),
    ({"arena__spawn_margin": (0.0, 6.0)}, "arena.spawn_margin must be"),
    ({"arena__spawn_margin": (-0.1, 1.0)}, "arena.spawn_margin must be"),
    ({"arena__joint_limit_tolerance": -1.0}, "arena.joint_limit_tolerance must be in"),
    ({"ants_reward__r_win": float("nan")}, "finite"),
    ({"bugs_reward__scales": {"chase": float("inf")}}, "finite"),
])
def test_out_of_range_settings_fail_before_building(override, message):
    with pytest.raises(ValueError, match=message):
        make_env("2a1b", **override)


def test_reward_preset_shortcut_and_term_scales_compose_in_any_order():
    a = make_env("2a1b", ants_reward__scales={"chase": 3.0}, ants_reward="stage2")
    b = make_env("2a1b", ants_reward="stage2", ants_reward__scales={"chase": 3.0})
    assert a.reward_scales["ants"] == b.reward_scales["ants"] == {"chase": 3.0}


def test_wide_rings_park_eliminated_agents_outside_them():
    from tests.envtools import place, step

    env = make_env("2a1b", num_envs=1, arena__radius=30.0)
    env.reset()
    place(env, 0, 0, 31.0, 0.0)  # Ant0 leaves a 30 m ring
    assert not step(env)["ants", "info", "alive"][0, 0, 0]
    a0 = env.world.agents[0]
    parked = env.sim.state_t[0, env.world.qpos_offset + a0.qpos[:2]].norm().item()
    assert parked > 31.0  # not parked inside the ring (40 m would be)


def test_bad_actions_are_rejected_with_clear_errors():
    env = make_env("2a1b", num_envs=2)
    td = env.rand_action(env.reset())
    td["ants", "action"] = torch.zeros(2, 2, 7)
    with pytest.raises(ValueError, match=r"\('ants', 'action'\) has shape \(2, 2, 7\); expected \(2, 2, 8\)"):
        env.step(td)
    td["ants", "action"] = torch.zeros(2, 2, 8, dtype=torch.long)
    with pytest.raises(TypeError, match="dtype"):
        env.step(td)
    bad = torch.zeros(2, 2, 8)
    bad[1, 0, 3] = float("nan")
    td["ants", "action"] = bad
    with pytest.raises(ValueError, match=r"NaN/inf in env\(s\) \[1\]"):
        env.step(td)


@pytest.mark.parametrize("profile", list(PROFILES))
def test_out_of_range_actions_are_clipped_to_bounds(profile):
    env = make_env("2a1b", num_envs=1, profile=profile)
    td = env.action_spec.zero()
    env.reset()
    td["ants", "action"][:] = 5.0
    td["bugs", "action"][:] = -5.0
    env.step(td)
    ant, bug = env.world.agents[0], env.world.agents[-1]
    if profile == "paper":  # the action spans the joint range
        hi, lo = ant.joint_range[:, 1], bug.joint_range[:, 0]
    else:  # the action is the target in radians, clipped to [-1, 1]
        hi, lo = [1.0] * 8, [-1.0] * 12
    assert torch.allclose(env.sim.ctrl_t[0, 0, :8], torch.as_tensor(hi, dtype=torch.float64))
    assert torch.allclose(env.sim.ctrl_t[0, 0, bug.ctrl], torch.as_tensor(lo, dtype=torch.float64))


@pytest.mark.parametrize("poison", [float("nan"), 1e6])
def test_divergent_world_is_reset_and_others_carry_on(poison):
    """The diverged world reports a truncated step from its last finite state; the reset that
    follows (as in a collector) respawns only it; the other worlds match a clean twin exactly."""
    def run(inject):
        env = make_env("2a1b", num_envs=3, seed=4)
        td = env.reset()
        g = torch.Generator().manual_seed(0)
        steps, roots = [], []
        for t in range(6):
            for team in ("ants", "bugs"):
                td[team, "action"] = torch.rand(env.action_spec[team, "action"].shape, generator=g) * 2 - 1
            if inject and t == 3:
                env.sim.state_t[1, env.world.qvel_offset + 2] = poison
            pre = env.sim.state_t.clone()
            td, root = env.step_and_maybe_reset(td)
            steps.append((td["next"].clone(), pre))
            roots.append(root.clone())
            td = root
        return env, steps, roots

    env, poisoned, roots = run(True)
    _, clean, _ = run(False)
    hit, pre = poisoned[3]
    assert hit["physics_reset"][:, 0].tolist() == [False, True, False]
    assert hit["truncated"][:, 0].tolist() == [False, True, False]
    assert hit["done"][:, 0].tolist() == [False, True, False] and not hit["terminated"][1].item()
    assert (hit["ants", "reward"][1] == 0).all() and (hit["bugs", "reward"][1] == 0).all()
    # The truncated step's next observation is finite: the pre-step state when that is finite (a
    # value bootstrap then reads a real state), else a fresh spawn (a corrupted input state).
    assert torch.isfinite(hit["ants", "observation"]).all()
    xy = pre[1, env.obs_builder.root_pos[:2, :2]].to(torch.float32)
    kept = torch.allclose(hit["ants", "observation"][1, :, 0:2], xy, atol=1e-6)
    assert kept == bool(torch.isfinite(pre[1]).all())
    # The collector-style reset respawned it: a fresh episode.
    assert roots[3]["episode_step"][1].item() == 0 and roots[3]["episode_step"][0].item() == 4
    assert env.physics_resets_total == 1
    for (a, _), (b, _) in zip(poisoned, clean):
        for i in (0, 2):
            assert torch.equal(a["ants", "observation"][i], b["ants", "observation"][i])


# Highest torso allowed under uniform random actions: the paper's capped servos barely lift an
# agent off its spawn height; the authors' unbounded kp-85 servos kick it up to ~3.5 m at most
# (experiments/scripts/physics_stability.py measured 3.45 m over 64 x 1000 steps).
MAX_HEIGHT = {"paper": 3.0, "authors": 6.0}


@pytest.mark.parametrize("profile", list(PROFILES))
def test_long_random_rollout_is_stable(profile):
    env = make_env("3a2b", num_envs=4, seed=11, profile=profile)
    data = env.rollout(1000, break_when_any_done=False)
    assert env.physics_resets_total == 0
    for team in ("ants", "bugs"):
        obs = data["next", team, "observation"]
        assert torch.isfinite(obs).all()
        # Body heights stay physical: nothing flies off or sinks through the floor.
        z = obs[..., 2]
        assert z.max() < MAX_HEIGHT[profile] and z.min() > 0.0
    assert data["next", "done"].sum() >= 4


def test_divergence_on_the_last_step_is_truncated_not_a_result():
    env = make_env("2a1b", num_envs=2, arena__episode_steps=3, seed=0, profile="paper")
    td = env.reset()
    for g, (x, y) in enumerate([(0.3, 0.0), (-0.3, 0.4), (0.0, -0.4)]):
        for b in range(2):
            env.sim.state_t[b, env.world.qpos_offset + env.world.agents[g].qpos[:2]] = torch.tensor(
                [x, y], dtype=torch.float64)
    td = env.action_spec.zero()
    for t in range(3):
        if t == 2:
            env.sim.state_t[1, env.world.qvel_offset + 2] = 1e6
        nxt = env.step(td)["next"]
    # env 0 reaches T: a draw that terminates; env 1 diverged on that step: truncated, no outcome.
    assert nxt["terminated"][:, 0].tolist() == [True, False]
    assert nxt["truncated"][:, 0].tolist() == [False, True]
    assert nxt["done"][:, 0].tolist() == [True, True]
    assert nxt["outcome"][:, 0].tolist() == [3, 0]
