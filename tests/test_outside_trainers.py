"""The outside-trainer paths of docs/outside-trainers.md, checked against hand computations: the
two-team PPO example built from TorchRL pieces (experiments/examples/two_team_ppo.py) and the
BenchMARL example (experiments/examples/benchmarl_ppo.py; skipped when benchmarl is absent)."""
import importlib.util
import math
import sys
from pathlib import Path

import pytest
import torch
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.objectives.utils import distance_loss

from eama.envs.marl import MASK

EXAMPLES = Path(__file__).resolve().parents[1] / "experiments" / "examples"


def load_example(name: str):
    spec = importlib.util.spec_from_file_location(f"eama_example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


ppo = load_example("two_team_ppo")
needs_benchmarl = pytest.mark.skipif(importlib.util.find_spec("benchmarl") is None,
                                     reason="benchmarl is not installed (optional: `make benchmarl`, docs/outside-trainers.md)")
TINY = dict(num_envs=4, episode_steps=10, steps_per_batch=30, iters=2, epochs=1, minibatches=2, hidden=8, seed=0)


@pytest.fixture(scope="module")
def batch():
    """One collected batch of the example's env and teams, advantages added (the seed gives eliminations)."""
    cfg = ppo.Config(**TINY)
    torch.manual_seed(cfg.seed)
    env = ppo.build_env(cfg)
    teams = [ppo.build_team(env, g, cfg) for g in env.group_map]
    frames = cfg.num_envs * cfg.steps_per_batch
    collector = Collector(env, TensorDictSequential(*[t.actor for t in teams]), frames_per_batch=frames, total_frames=frames)
    data = next(iter(collector))
    collector.shutdown()
    ppo.add_advantages(teams, data)
    assert (~data["ants", "mask"]).any(), "the fixture's seed must eliminate an ant before its episode ends"
    return cfg, teams, data


def _gae_by_hand(critic, data, group, gamma, lmbda):
    """GAE by the textbook backward recursion, with each agent's episode end derived from the
    elimination mask (out after the step) and the world's root flags, not read from its done keys."""
    with torch.no_grad():
        v = critic(data.clone())[group, "state_value"][..., 0]
        v_next = critic(data["next"].clone())[group, "state_value"][..., 0]
    r = data["next", group, "reward"][..., 0]
    out = ~data["next", group, MASK][..., 0]
    done = (out | data["next", "done"]).float()
    term = (out | data["next", "terminated"]).float()
    adv = torch.zeros_like(r)
    gae = torch.zeros_like(r[:, 0])
    for t in reversed(range(r.shape[1])):
        delta = r[:, t] + gamma * (1 - term[:, t]) * v_next[:, t] - v[:, t]
        gae = delta + gamma * lmbda * (1 - done[:, t]) * gae
        adv[:, t] = gae
    return adv, adv + v


def test_gae_runs_on_each_agents_own_dones_under_its_team(batch):
    cfg, teams, data = batch
    for t in teams:
        g = t.group
        adv, target = _gae_by_hand(t.loss.critic_network, data, g, cfg.gamma, cfg.lmbda)
        torch.testing.assert_close(data[g, "advantage"][..., 0], adv, rtol=1e-4, atol=1e-5)
        torch.testing.assert_close(data[g, "value_target"][..., 0], target, rtol=1e-4, atol=1e-5)
    assert "advantage" not in data.keys() and "value_target" not in data.keys()  # group-scoped keys only
    # an eliminated ant is done before its episode ends (its own done, not the root's), and a step
    # that starts eliminated (reward 0, terminated) has the target 0
    assert (data["next", "ants", "done"] & ~data["next", "done"].unsqueeze(-2)).any()
    dead = ~data["ants", "mask"]
    assert torch.equal(data["ants", "value_target"][dead], torch.zeros_like(data["ants", "value_target"][dead]))


def _clip_objective(loss, td, group):
    """ClipPPO's objective by hand: -min(r A, clip(r) A) per agent-step, r = pi/pi_old, and the critic term."""
    with torch.no_grad():
        dist = loss.actor_network.get_dist(td)
        ratio = (dist.log_prob(td[group, "action"]) - td[group, "log_prob"]).exp()
        adv = td[group, "advantage"].squeeze(-1)
        eps = float(loss.clip_epsilon)
        obj = -torch.minimum(ratio * adv, ratio.clamp(1 - eps, 1 + eps) * adv)
        value = loss.critic_network(td.clone())[group, "state_value"]
        critic = float(loss.critic_coeff) * distance_loss(td[group, "value_target"], value, loss.loss_critic_type).squeeze(-1)
    return obj, critic


def test_masked_agent_steps_leave_the_ppo_loss(batch):
    _, teams, data = batch
    flat = data.reshape(-1)
    ants = teams[0]
    assert ants.group == "ants"
    with torch.no_grad():
        vals = ants.loss(flat)
    obj, critic = _clip_objective(ants.loss, flat, "ants")
    live = flat["ants", "mask"].squeeze(-1)
    assert torch.isfinite(vals["loss_objective"]) and torch.isfinite(vals["loss_critic"])
    torch.testing.assert_close(vals["loss_objective"], obj[live].mean(), rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(vals["loss_critic"], critic[live].mean(), rtol=1e-4, atol=1e-6)
    # the unmasked means differ: the mask is doing something here
    assert not torch.isclose(critic.mean(), critic[live].mean(), rtol=1e-3)


def test_each_agent_episode_return_is_counted_once(batch):
    cfg, _, data = batch
    got = ppo.finished_returns(data, "ants")
    # by hand: walk each world's steps, summing each ant's rewards (arena units) until its own episode ends
    reward = data["next", "ants", "reward"][..., 0] / cfg.reward_scale
    done, mask, root = data["next", "ants", "done"][..., 0], data["ants", "mask"][..., 0], data["next", "done"][..., 0]
    expected = []
    for b in range(data.shape[0]):
        acc = torch.zeros(reward.shape[-1])
        for t in range(data.shape[1]):
            acc += torch.where(mask[b, t], reward[b, t], 0.0)
            expected += [float(acc[i]) for i in range(acc.numel()) if mask[b, t, i] and done[b, t, i]]
            if root[b, t]:
                acc.zero_()
    assert got.numel() == len(expected) > 0
    torch.testing.assert_close(got, torch.tensor(expected), rtol=1e-4, atol=1e-2)
    naive = data["next", "ants", "episode_reward"][data["next", "ants", "done"]]  # the tutorial's count
    assert naive.numel() > got.numel()  # an eliminated ant counted again at each later step


def test_two_team_ppo_trains_at_a_tiny_size(capsys):
    cfg = ppo.Config(**TINY)
    rows = ppo.train(cfg)
    assert [r["iter"] for r in rows] == [0, 1] and rows[-1]["frames"] == 2 * cfg.num_envs * cfg.steps_per_batch
    for r in rows:
        for g in ("ants", "bugs"):
            assert all(math.isfinite(r[f"{g}/{k}"]) for k in ("loss_objective", "loss_critic", "loss_entropy"))
            assert 0 < r[f"{g}/live_fraction"] <= 1
    assert "ants/return_mean=" in capsys.readouterr().out


def test_two_team_ppo_command_line(capsys):
    assert ppo.parse(["iters=3", "centralised_critic=false", "lr=1e-3"]) == ppo.Config(iters=3, centralised_critic=False,
                                                                                        lr=1e-3)
    for bad, says in (["iters=0"], "iters"), (["nope=1"], "unknown key"), (["lr=fast"], "valid float"), \
                      (["reward_scale=nan"], "reward_scale"):
        with pytest.raises(SystemExit, match=says):
            ppo.parse(bad)
    ppo.main(["--help"])
    out = capsys.readouterr().out
    assert "reward_scale=0.001" in out and "centralised_critic=True" in out


def test_reward_scale_example_reports_the_rank_rewards_of_the_formula():
    scale = load_example("reward_scale")
    parts = scale.measure("2a1b", "authors", num_envs=2, seed=0, episode_steps=20)
    values = [2000 - (k - 1) * 4000 / 3 for k in (1, 2, 3)]  # authors' composite: r_win 2000, spread 2, N = 3
    for team in ("ants", "bugs"):
        p = parts[team]
        assert len(p["rank"]) == len(p["return"]) > 0
        assert all(min(abs(r - v) for v in values) < 1e-2 for r in p["rank"]), p["rank"]
        lo, hi = min(p["dense"]), max(p["dense"])  # a return is its rank reward plus at most T dense steps
        assert all(20 * min(lo, 0) - 1e-3 <= ret - r <= 20 * max(hi, 0) + 1e-3 for ret, r in zip(p["return"], p["rank"]))


@needs_benchmarl
@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_benchmarl_example_trains_evaluates_and_masks(algo, tmp_path):
    bm = load_example("benchmarl_ppo")
    cfg = bm.parse([f"algo={algo}", "episode_steps=10", "frames=80", "frames_per_batch=40", "n_envs=2", "minibatch_iters=2",
                    "minibatch_size=20", "evaluation_interval=40", "evaluation_episodes=1", f"out={tmp_path}"])
    exp = bm.build(cfg)
    seen = []
    exp.losses["ants"].register_forward_pre_hook(lambda loss, args: seen.append(args[0].detach().clone()))
    exp.run()  # evaluation included (the documented config: no video, CSV logger)
    assert exp.n_iters_performed == 2
    assert any(tmp_path.rglob("eval_reward_episode_reward_mean.csv")), sorted(p.name for p in tmp_path.rglob("*.csv"))
    mb = torch.cat(seen)
    live = mb["ants", "mask"].squeeze(-1)
    assert (~live).any(), "the seed must eliminate an ant in a training minibatch"
    with torch.no_grad():
        vals = exp.losses["ants"](mb)
    obj, critic = _clip_objective(exp.losses["ants"], mb, "ants")
    torch.testing.assert_close(vals["loss_objective"], obj[live].mean(), rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(vals["loss_critic"], critic[live].mean(), rtol=1e-4, atol=1e-6)
    assert not torch.isclose(critic.mean(), critic[live].mean(), rtol=1e-3)


@needs_benchmarl
def test_benchmarl_task_scales_both_teams_rewards():
    from torchrl.envs import Compose, TransformedEnv

    from eama.envs import reward_terms
    from eama.envs.benchmarl_task import sumo_task

    task = sumo_task("2a1b", reward_scale=1e-3)
    base = task.get_env_fun(num_envs=2, continuous_actions=True, seed=0, device="cpu")()
    env = TransformedEnv(base, Compose(*task.get_env_transforms(base)))
    td = env.reset()
    nxt = env.step(td.update(env.full_action_spec.zero()))["next"]
    for g in ("ants", "bugs"):
        arena = sum(reward_terms(nxt, g).values())  # the unscaled terms the arena also reports
        assert arena.abs().sum() > 0
        torch.testing.assert_close(nxt[g, "reward"], 1e-3 * arena, rtol=1e-5, atol=1e-8)
    bad = sumo_task("2a1b", reward_scale=0.0)
    with pytest.raises(ValueError, match="reward_scale must be a positive finite number, got 0.0"):
        bad.get_env_transforms(base)


@needs_benchmarl
def test_benchmarl_example_video_is_checked_before_training(tmp_path):
    bm = load_example("benchmarl_ppo")
    argv = ["video=true", "episode_steps=10", "frames=40", "frames_per_batch=40", "n_envs=2", "minibatch_iters=1",
            "minibatch_size=20", "evaluation_interval=40", "evaluation_episodes=1", f"out={tmp_path}"]
    why = bm.video_missing()
    if why is not None:  # eama's own install: torchcodec absent; the run stops before any frame is collected
        with pytest.raises(SystemExit, match=r"video=true needs torchcodec with FFmpeg's libraries \(.+\)"):
            bm.build(bm.parse(argv))
        assert not any(tmp_path.rglob("*.csv"))
        return
    bm.build(bm.parse(argv)).run()  # torchcodec and FFmpeg present (docs/outside-trainers.md): the video is written
    (video,) = tmp_path.rglob("eval_video_0.mp4")
    assert video.stat().st_size > 0
