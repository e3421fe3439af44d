"""The recipes of docs/extending.md that no other test covers: an arena preset as an `env=` group
file, and a new scenario trained at smoke size. (Models: tests/test_registry.py and the registry-
parametrised tests/test_policy.py; reward terms: tests/test_registry.py; attribution stages:
tests/test_attribution_pipeline.py; callbacks: tests/test_callbacks.py.)"""
import math

import torch

from eama.envs import make_env
from eama.storage.checkpoint import load_checkpoint
from eama.training.collection import arena_overrides
from eama.training.experiment import compose_config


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


def test_the_recipes_in_docs_extending_run_as_written(tmp_path, monkeypatch):
    """docs/extending.md's Python snippets, executed as written: the model trains at smoke size through
    the CLI's composition, the reward term is reported, the stage registers, the callback stops a run."""
    import dataclasses
    import re
    import subprocess
    import sys
    from pathlib import Path

    import eama.attribution.runner as runner
    from eama.envs import reward_terms
    from eama.envs.rewards import unregister_term
    from eama.models.registry import unregister_model
    from eama.training.experiment import Experiment

    text = (Path(__file__).resolve().parents[1] / "docs" / "extending.md").read_text()
    model_src, term_src, stage_src, callback_src = re.findall(r"```python\n(.*?)```", text, re.S)
    monkeypatch.setattr(runner, "STAGES", dict(runner.STAGES))  # the stage registers into a copy
    # The recipe's module passes the project's lint as written (`make test` lints eama/).
    lint = subprocess.run([sys.executable, "-m", "ruff", "check", "--stdin-filename", "eama/models/gated.py", "-"],
                          input=model_src, capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
    assert lint.returncode == 0, lint.stdout + lint.stderr
    # Registered under a name of its own, so a user who followed the recipe (eama/models/gated.py) keeps theirs.
    model_src = model_src.replace('register_model("gated"', 'register_model("doc_recipe_gated"')
    try:
        exec(model_src, {})
        cfg = compose_config(["experiment=smoke", "teams.ants.arch=doc_recipe_gated", "teams.bugs.arch=doc_recipe_gated",
                              "teams.ants.doc_recipe_gated.hidden=32"])
        summary = Experiment(dataclasses.replace(cfg, run_dir=str(tmp_path / "gated"))).run()
        ck = load_checkpoint(summary["checkpoint"])
        assert ck["teams"]["ants"]["arch"] == "doc_recipe_gated" and ck["teams"]["ants"]["model_kwargs"]["hidden"] == 32
        exec("from eama.envs.rewards import TeamFrame, reward_term\nimport torch\n" + term_src, {})
        env = make_env("2a1b", num_envs=2, seed=0, ants_reward__scales__near_opponent=0.1)
        term = reward_terms(env.rand_step(env.reset())["next"], "ants")["near_opponent"]
        assert set(term.unique().tolist()) <= {0.0, 0.1}  # scaled indicator
        env.close()
        exec(stage_src, {})
        assert list(runner.STAGES)[-1] == "squared_logits"
        src = callback_src.replace('["scenario=3a2b"]', f'["experiment=smoke", "train.epochs=4", "run_dir={tmp_path / "cb"}"]')
        src = src.replace("> 0.9", ">= 0.0")  # stop at the first epoch that has a win rate
        exec(src, {})
        assert not (tmp_path / "cb" / "summary.json").exists() and (tmp_path / "cb" / "checkpoints" / "last.pt").is_file()
    finally:
        unregister_model("doc_recipe_gated")
        unregister_term("near_opponent")
