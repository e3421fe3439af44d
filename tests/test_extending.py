"""The recipes of docs/extending.md that no other test covers: an arena preset as an `env=` group
file, and a new scenario trained at smoke size. (Models: tests/test_registry.py and the registry-
parametrised tests/test_policy.py; reward terms: tests/test_registry.py; attribution stages:
tests/test_attribution_pipeline.py; callbacks: tests/test_callbacks.py.)"""
import math

import torch

from eama.checkpoint import load_checkpoint
from eama.collection import arena_overrides
from eama.envs import make_env
from eama.experiment import compose_config


def test_env_group_presets_change_only_what_they_name():
    plain = make_env("2a1b", num_envs=1, **arena_overrides(compose_config([]))).cfg
    bound = make_env("2a1b", num_envs=1, **arena_overrides(compose_config(["env=gear_bound"]))).cfg
    assert math.isinf(plain.ant.max_torque) and math.isinf(plain.bug.max_torque)  # the authors' unbounded servo
    assert bound.ant.max_torque == 15.0 and bound.bug.max_torque == 15.0  # conf/env/gear_bound.yaml
    assert bound.ant.kp == plain.ant.kp and bound.arena == plain.arena and bound.physics == plain.physics
    # a size preset still edits the same section on top of the group
    assert arena_overrides(compose_config(["env=gear_bound", "experiment=smoke"]))["arena__episode_steps"] == 16


def test_a_new_scenario_trains_at_smoke_size(smoke_run):
    summary = smoke_run("scenario.num_ants=4", "scenario.num_bugs=2", "arch=mlp")
    ck = load_checkpoint(summary["checkpoint"], scenario="4a2b", teams=["ants", "bugs"])
    # the observation layout (Appendix A.7): 5 + 27 per ant + 35 per bug (156 for the paper's 3a2b)
    assert ck["teams"]["ants"]["model_kwargs"]["obs_dim"] == 5 + 27 * 4 + 35 * 2 == 183
    assert ck["teams"]["ants"]["model_kwargs"]["n_agents"] == 4 and ck["teams"]["bugs"]["model_kwargs"]["n_agents"] == 2
    assert [p["name"] for p in summary["phases"]] == ["stage1", "stage2"]
    assert summary["phases"][-1]["eval"]["eval/episodes"] == 2
    state = ck["teams"]["ants"]["model_state"]
    assert all(torch.isfinite(v).all() for v in state.values() if v.is_floating_point())
