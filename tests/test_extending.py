"""docs/extending.md's recipes, run as written: each recipe's code passes the project's lint as the file
it says to write (`make test` lints eama/), its YAML keeps the conf folder's rules, and what it adds
trains, is reported or stops a run, under a name of its own (a recipe you followed, e.g.
eama/models/gated.py, stays registered as it is). Also the recipes no other test covers: an arena
preset as an `env=` group file, and a new scenario trained at smoke size."""
import dataclasses
import math
import re
import subprocess
import sys
from pathlib import Path

import torch

from eama.envs import make_env
from eama.schema.compose import compose_config
from eama.storage.checkpoint import load_checkpoint
from eama.storage.metrics_log import read_metrics
from eama.training.collection import arena_overrides
from eama.training.experiment import Experiment
from tests.test_config import uncommented_keys

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["teams.ants.mlp.hidden=[16]", "teams.bugs.mlp.hidden=[16]"]


def recipe(title: str) -> dict[str, list[str]]:
    """The fenced code blocks of the section `## {title}` of docs/extending.md, by language."""
    text = (ROOT / "docs" / "extending.md").read_text()
    assert f"\n## {title}\n" in text, f"docs/extending.md has no section {title!r}"
    section = text.split(f"\n## {title}\n", 1)[1].split("\n## ", 1)[0]
    blocks: dict[str, list[str]] = {}
    for lang, code in re.findall(r"```(\w+)\n(.*?)```", section, re.S):
        blocks.setdefault(lang, []).append(code)
    return blocks


def lint(source: str, as_file: str) -> None:
    """ruff, as `make test` runs it, on `source` written to `as_file`."""
    r = subprocess.run([sys.executable, "-m", "ruff", "check", "--stdin-filename", as_file, "-"], input=source,
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr


def group_file(tmp_path: Path, group: str, name: str, text: str) -> str:
    """`text` as conf/<group>/<name>.yaml in a folder Hydra also searches; returns the override naming it."""
    (tmp_path / "conf" / group).mkdir(parents=True, exist_ok=True)
    (tmp_path / "conf" / group / f"{name}.yaml").write_text(text)
    return f"hydra.searchpath=[file://{tmp_path / 'conf'}]"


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




def test_the_architecture_recipe_works_as_written(tmp_path, restore_registries):
    from tests import test_policy, test_registry

    (code,), (yaml_text,) = recipe("A feed-forward architecture")["python"], recipe("A feed-forward architecture")["yaml"]
    lint(code, "eama/models/gated.py")
    assert yaml_text.startswith("# @package _global_\n") and not uncommented_keys(yaml_text)
    name = "doc_recipe_gated"
    exec(code.replace('register_model("gated"', f'register_model("{name}"'), {})
    # The contract tests run over the registry: `make test` runs these on the new arch.
    test_policy.test_team_model_contract(name)
    test_policy.test_rollout_log_prob_equals_get_dist(name, 3)
    test_policy.test_deterministic_mode_gives_means(name)
    test_registry.test_model_constructor_defaults_are_its_options_defaults()
    search = group_file(tmp_path, "arch", name, yaml_text.replace("gated", name))
    cfg = compose_config(["experiment=smoke", search, f"arch={name}", f"teams.ants.{name}.hidden=32"])
    summary = Experiment(dataclasses.replace(cfg, run_dir=str(tmp_path / "run"))).run()
    ck = load_checkpoint(summary["checkpoint"])
    assert [ck["teams"][t]["arch"] for t in ("ants", "bugs")] == [name, name]
    assert ck["teams"]["ants"]["model_kwargs"]["hidden"] == 32 and ck["teams"]["bugs"]["model_kwargs"]["hidden"] == 64


def test_the_reward_term_recipe_works_as_written(restore_registries):
    import eama.envs.rewards as rewards
    from eama.envs import reward_terms

    (code,) = recipe("A reward term")["python"]
    own = (ROOT / "eama" / "envs" / "rewards.py").read_text()
    lint(own if "def near_opponent(" in own else own + "\n\n" + code, "eama/envs/rewards.py")  # appended, as it says
    name = "doc_recipe_near_opponent"
    space = dict(vars(rewards))
    exec(code.replace("def near_opponent(", f"def {name}("), space)
    term = space[name]
    # by hand: the agent at the origin, a live opponent 3 m away and an eliminated one 0.5 m away -> 0; 0.8 m -> 1
    frame = rewards.TeamFrame(xy=torch.zeros(1, 1, 2), prev_xy=torch.zeros(1, 1, 2), quat=torch.zeros(1, 1, 4),
                              joint_pos=torch.zeros(1, 1, 8), torque=torch.zeros(1, 1, 8),
                              opp_xy=torch.tensor([[[3.0, 0.0], [0.5, 0.0]]]), opp_alive=torch.tensor([[True, False]]),
                              rank=torch.zeros(1, 1), finished=torch.zeros(1, 1, dtype=torch.bool), n_total=3, r_win=1.0,
                              rank_spread=1.0, limit_tolerance=0.01)
    assert rewards.TERMS[name](frame).tolist() == [[0.0]]
    frame.opp_xy[0, 0] = torch.tensor([0.0, 0.8])
    assert rewards.TERMS[name](frame).tolist() == [[1.0]] and rewards.TERMS[name].params == {"radius": 1.0}
    assert term is not None and rewards.TERMS[name].scale == 0.0  # off by default
    env = make_env("2a1b", num_envs=2, seed=0, **{f"ants_reward__scales__{name}": 0.1})
    nxt = env.rand_step(env.reset())["next"]
    terms = reward_terms(nxt, "ants")
    assert set(terms[name].unique().tolist()) <= {0.0, 0.1}  # scaled indicator
    torch.testing.assert_close(sum(terms.values()), nxt["ants", "reward"])
    env.close()


def test_the_learner_recipe_works_as_written(tmp_path, restore_registries):
    from tests import test_learners

    (code,), (yaml_text,) = recipe("A team learner")["python"], recipe("A team learner")["yaml"]
    lint(code, "eama/algo/pg.py")
    assert not uncommented_keys(yaml_text)
    name = "doc_recipe_pg"
    exec(code.replace('register_learner("pg")', f'register_learner("{name}")'), {})
    # The contract tests run over the registry: `make test` runs these on the new learner.
    collected = test_learners.collect(tmp_path / "collect")
    test_learners.test_a_learner_trains_its_own_team_only(collected, name)
    test_learners.test_a_learner_resumes_from_its_state_dict(collected, name, tmp_path)
    test_learners.test_reset_optimizer_is_a_fresh_start(collected, name)
    search = group_file(tmp_path, "algo", name, yaml_text.replace("name: pg", f"name: {name}"))
    cfg = compose_config(["experiment=smoke", "arch=mlp", *SMALL, search, f"algo={name}"])
    assert (cfg.algo.name, cfg.algo.lr) == (name, 1e-3)
    summary = Experiment(dataclasses.replace(cfg, run_dir=str(tmp_path / "run"))).run()
    m = read_metrics(summary["run_dir"])
    assert {e for e, _ in m["train/ants/policy_loss"]} == {1, 2} and all(math.isfinite(v) for _, v in m["train/bugs/value_loss"])
    assert load_checkpoint(summary["checkpoint"])["config"]["algo"]["name"] == name


def test_the_stage_and_callback_recipes_work_as_written(tmp_path, restore_registries):
    import eama.attribution.runner as runner

    (stage_src,) = recipe("An attribution stage")["python"]
    (callback_src,) = recipe("Behaviour in the training loop")["python"]
    lint(stage_src, "my_stage.py")
    lint(callback_src, "my_callback.py")
    exec(stage_src.replace('"squared_logits"', '"doc_recipe_squared_logits"').replace('"w2"', '"doc_recipe_w2"'), {})
    assert list(runner.STAGES)[-1] == "doc_recipe_squared_logits"
    src = callback_src.replace('["scenario=3a2b"]', f'["experiment=smoke", "train.epochs=4", "run_dir={tmp_path / "cb"}"]')
    src = src.replace("> 0.9", ">= 0.0")  # stop at the first epoch that has a win rate
    exec(src, {})
    assert not (tmp_path / "cb" / "summary.json").exists() and (tmp_path / "cb" / "checkpoints" / "last.pt").is_file()
