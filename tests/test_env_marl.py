"""TorchRL's multi-agent conventions on the arena: group_map, (team, "info"), TorchRL's own
MultiAgentMLP / RewardSum / Collector on it, the EliminationMask transform, render, BenchMARL guard."""
import importlib.util

import numpy as np
import pytest
import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs import Compose, RewardSum, TransformedEnv
from torchrl.envs.utils import check_env_specs, step_mdp
from torchrl.modules import MultiAgentMLP

from eama.envs import make_env
from eama.envs.marl import EliminationMask, mask_loss
from tests.envtools import place


def test_group_map_follows_torchrl_convention():
    env = make_env("3a2b", num_envs=2)
    assert env.group_map == {"ants": ["ants_0", "ants_1", "ants_2"], "bugs": ["bugs_0", "bugs_1"]}
    for group, agents in env.group_map.items():
        assert env.full_observation_spec[group].shape == (2, len(agents))
        assert env.full_action_spec[group, "action"].shape[:2] == (2, len(agents))
    info = env.full_observation_spec["ants", "info"]
    assert {"alive", "rank"} <= set(info.keys()) and all(k in ("alive", "rank") or k.startswith("reward_")
                                                         for k in info.keys())
    assert set(env.full_observation_spec["ants"].keys()) == {"observation", "info"}


def _policy(env):
    """One TorchRL MultiAgentMLP per team, input = the group's observation, built from the specs."""
    mods = []
    for group, agents in env.group_map.items():
        obs = env.full_observation_spec[group, "observation"]
        act = env.full_action_spec[group, "action"]
        net = MultiAgentMLP(n_agent_inputs=obs.shape[-1], n_agent_outputs=act.shape[-1], n_agents=len(agents),
                            centralized=False, share_params=True, depth=1, num_cells=16, activation_class=torch.nn.Tanh)
        mods.append(TensorDictModule(net, in_keys=[(group, "observation")], out_keys=[(group, "action")]))
    return mods


def test_torchrl_multiagent_mlp_sees_observation_only():
    env = make_env("2a1b", num_envs=2)
    assert env.full_observation_spec["ants", "observation"].shape[-1] == 94  # not 102: the extras are in info
    ants, bugs = _policy(env)
    td = bugs(ants(env.reset()))
    assert td["ants", "action"].shape == (2, 2, 8) and td["bugs", "action"].shape == (2, 1, 12)


def test_collector_rollout_with_reward_sum_and_elimination_mask():
    base = make_env("2a1b", num_envs=2, arena__episode_steps=10, seed=0)
    keys = [(g, "reward") for g in base.group_map]  # a world resets both teams: the root _reset (as BenchMARL)
    env = TransformedEnv(base, Compose(EliminationMask(), RewardSum(in_keys=keys, reset_keys=["_reset"] * len(keys))))
    check_env_specs(env)
    ants, bugs = _policy(env)
    collector = Collector(env, policy=TensorDictSequential(ants, bugs), frames_per_batch=2 * 24, total_frames=2 * 24)
    data = next(iter(collector))
    collector.shutdown()
    assert data.batch_size == (2, 24)
    for g in base.group_map:
        assert data[g, "mask"].dtype == torch.bool
        assert torch.equal(data[g, "mask"], data[g, "info", "alive"])
        er = data["next", g, "episode_reward"]
        assert er.shape == data["next", g, "reward"].shape
    done = data["next", "done"][..., 0]
    assert done.any()
    # the running sum restarts after an episode end
    b, t = done.nonzero()[0].tolist()
    if t + 1 < 24:
        assert torch.allclose(data["next", "ants", "episode_reward"][b, t + 1], data["next", "ants", "reward"][b, t + 1])


def test_elimination_mask_keeps_eliminated_agents_done_with_zero_reward():
    base = make_env("2a1b", num_envs=1, seed=0, ants_reward="stage1")
    env = TransformedEnv(base, EliminationMask())
    td = env.reset()
    assert td["ants", "mask"].all()
    place(base, 0, 0, 5.0, 0.0)  # Ant0 outside the ring
    td = env.step(td.update(env.full_action_spec.zero()))
    nxt = td["next"]
    assert nxt["ants", "mask"][0, :, 0].tolist() == [False, True]
    assert td["ants", "mask"][0, 0, 0]  # the elimination step itself is live
    assert nxt["ants", "terminated"][0, 0, 0] and not nxt["ants", "terminated"][0, 1, 0]
    for _ in range(3):  # every later step of Ant0: done, terminated, reward 0, masked out
        td = step_mdp(td).update(env.full_action_spec.zero())
        td["ants", "action"] = torch.ones(1, 2, 8)
        td = env.step(td)
        nxt = td["next"]
        assert not td["ants", "mask"][0, 0, 0]
        assert nxt["ants", "done"][0, 0, 0] and nxt["ants", "terminated"][0, 0, 0]
        assert nxt["ants", "reward"][0, 0, 0] == 0


def test_transform_zeroes_rewards_a_reward_transform_would_give_dead_agents():
    base = make_env("2a1b", num_envs=1, seed=0)
    env = TransformedEnv(base, EliminationMask(groups=["ants", "bugs"]))
    td = env.reset()
    td["ants", "mask"][0, 1] = False  # as if Ant1 were out
    td["ants", "info", "alive"][0, 1] = False
    td.update(env.full_action_spec.zero())
    nxt = env.step(td)["next"]
    assert nxt["ants", "reward"][0, 1, 0] == 0 and nxt["ants", "done"][0, 1, 0]


def _ants_ppo_loss(obs: int):
    """A TorchRL ClipPPOLoss for the ants of a 2a1b arena (observation size `obs`), group-scoped keys, masked."""
    from tensordict.nn import NormalParamExtractor
    from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator
    from torchrl.objectives import ClipPPOLoss

    net = torch.nn.Sequential(MultiAgentMLP(obs, 16, 2, centralized=False, share_params=True, depth=1, num_cells=16),
                              NormalParamExtractor())
    actor = ProbabilisticActor(TensorDictModule(net, [("ants", "observation")], [("ants", "loc"), ("ants", "scale")]),
                               in_keys=[("ants", "loc"), ("ants", "scale")], out_keys=[("ants", "action")],
                               distribution_class=TanhNormal, return_log_prob=True,
                               log_prob_key=("ants", "log_prob"))
    critic = ValueOperator(MultiAgentMLP(obs, 1, 2, centralized=True, share_params=True, depth=1, num_cells=16),
                           in_keys=[("ants", "observation")], out_keys=[("ants", "state_value")])
    loss = ClipPPOLoss(actor, critic, normalize_advantage=False)
    loss.set_keys(action=("ants", "action"), sample_log_prob=("ants", "log_prob"), value=("ants", "state_value"),
                  advantage=("ants", "advantage"), value_target=("ants", "value_target"))
    return mask_loss(loss, "ants"), actor


def test_masked_torchrl_ppo_loss_ignores_eliminated_agent_steps():
    env = make_env("2a1b", num_envs=2)
    obs = env.full_observation_spec["ants", "observation"].shape[-1]
    loss, actor = _ants_ppo_loss(obs)
    g = torch.Generator().manual_seed(0)
    td = env.reset().select("ants")
    td["ants", "observation"] = torch.randn(2, 2, obs, generator=g)
    with torch.no_grad():
        actor(td)
    td["ants", "advantage"] = torch.randn(2, 2, 1, generator=g)
    td["ants", "value_target"] = torch.randn(2, 2, 1, generator=g)
    td["ants", "mask"] = torch.tensor([[True, False], [True, True]])[..., None]
    a = loss(td.clone())
    other = td.clone()
    other["ants", "advantage"][0, 1] = 1e3  # the dead agent-step's data changes nothing
    other["ants", "value_target"][0, 1] = -1e3
    b = loss(other)
    for k in ("loss_objective", "loss_critic"):
        assert torch.allclose(a[k], b[k]), k
    del other["ants", "mask"]  # a loss skips a missing mask silently: mask_loss makes that an error
    with pytest.raises(KeyError, match=r"no \('ants', 'mask'\) entry to mask with; append eama.envs.marl.EliminationMask"):
        loss(other)


def test_mask_loss_refuses_a_loss_that_takes_no_mask():
    # torchrl < 0.15 (what a plain `pip install benchmarl` installs) has no LossModule.loss_mask_key:
    # setting it would be a silent no-op; any such module is refused, naming the versions
    with pytest.raises(TypeError, match=r"MSELoss takes no loss mask under torchrl 0\.15\.\d+ \(benchmarl .*\); "
                                        r"masks need torchrl>=0\.15"):
        mask_loss(torch.nn.MSELoss(), "ants")


def test_importing_the_benchmarl_task_readies_torchrl_for_benchmarl(monkeypatch):
    import torchrl
    import torchrl.collectors as collectors

    import eama.envs.benchmarl_task as bt

    monkeypatch.delattr(collectors, "SyncDataCollector", raising=False)  # torchrl 0.15 has no such name
    monkeypatch.setattr(bt, "_CLASSES", bt._CLASSES)  # the reload replaces it: keep built task classes
    importlib.reload(bt)
    assert collectors.SyncDataCollector is collectors.Collector  # the name BenchMARL 1.5.2 imports
    monkeypatch.setattr(torchrl, "__version__", "0.11.1")  # as a plain `pip install benchmarl` leaves it
    with pytest.raises(ImportError, match=r"torchrl 0\.11\.1 is installed; eama needs torchrl>=0\.15 .*make benchmarl"):
        bt.sumo_task("2a1b")


def test_render_rgb_array_is_world_zero():
    env = make_env("2a1b", num_envs=2, seed=0)
    env.reset()
    frame = env.render(mode="rgb_array", width=64, height=48)
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 0
    assert np.array_equal(env.render(width=64, height=48), frame)
    with pytest.raises(ValueError, match="rgb_array"):
        env.render(mode="human")
    env.close()


@pytest.mark.skipif(importlib.util.find_spec("benchmarl") is not None, reason="benchmarl is installed")
def test_benchmarl_task_import_guard():
    import eama.envs.benchmarl_task as bt  # imports without benchmarl

    with pytest.raises(ImportError, match="needs the 'benchmarl' package"):
        bt.sumo_task("2a1b")
    with pytest.raises(ImportError, match="benchmarl"):
        bt.SumoTaskClass  # noqa: B018


@pytest.mark.skipif(importlib.util.find_spec("benchmarl") is None, reason="benchmarl is not installed (optional)")
def test_benchmarl_mappo_runs_on_the_arena(tmp_path):
    from eama.envs.benchmarl_task import sumo_task  # first: readies torchrl for BenchMARL

    # isort: split
    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    from eama.envs.marl import mask_benchmarl_losses

    cfg = ExperimentConfig.get_from_yaml()
    cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
    cfg.max_n_iters, cfg.max_n_frames = 2, None
    cfg.on_policy_collected_frames_per_batch, cfg.on_policy_n_envs_per_worker = 40, 2
    cfg.on_policy_n_minibatch_iters, cfg.on_policy_minibatch_size = 1, 20
    cfg.evaluation, cfg.render, cfg.loggers, cfg.create_json = False, False, [], False
    cfg.save_folder, cfg.checkpoint_interval, cfg.checkpoint_at_end = str(tmp_path), 0, False
    model = MlpConfig(num_cells=[16], activation_class=torch.nn.Tanh, layer_class=torch.nn.Linear)
    exp = Experiment(task=sumo_task("2a1b", arena__episode_steps=10), algorithm_config=MappoConfig.get_from_yaml(),
                     model_config=model, critic_model_config=model, seed=0, config=cfg)
    mask_benchmarl_losses(exp)
    assert exp.losses["ants"].loss_mask_key == ("ants", "mask")
    first = [p.shape for n, p in exp.policy.named_parameters() if n.endswith("params.0.weight")]
    assert len(first) == 2 and all(s[-1] == 94 for s in first), first  # a 2a1b agent's observation, no extras
    exp.run()
    assert exp.n_iters_performed == 2


def test_env_package_imports_nothing_above_it():
    import subprocess
    import sys

    mods = "eama.envs, eama.envs.render, eama.envs.describe, eama.envs.episodes, eama.envs.marl, eama.envs.benchmarl_task"
    code = (f"import {mods}, sys; print(sorted(m for m in sys.modules if m.startswith('eama.') "
            "and not m.startswith('eama.envs')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"
