"""Registries and contracts: a toy model and a toy reward term, registered here, need no other
edit to train, evaluate and be reported; eama.models is a leaf; every default lives once; stored
configs of older versions load (eama.schema.compat.upgrade_config_dict)."""
import ast
import dataclasses
import json
import re
from pathlib import Path

import pytest
import torch
import yaml

from eama.models.registry import register_model, registered_models
from eama.schema.compose import compose_config
from eama.schema.config import Config, ConfigError, TeamConfig, from_dict
from eama.schema.defaults import CONF_DIR
from eama.training.experiment import Experiment
from tests.toys import ToyModel, ToyOptions

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def toy_model(restore_registries):
    register_model("toy", options=ToyOptions, cls=ToyModel)  # gone after the test, with nothing else touched
    return "toy"


def test_a_registered_toy_model_trains_and_evaluates(tmp_path, toy_model):
    from eama.evaluation.play import evaluate_checkpoints
    from eama.storage.checkpoint import team_model

    assert "toy" in registered_models()
    cfg = compose_config(["experiment=smoke", "teams.ants.arch=toy", "teams.bugs.arch=toy", "teams.ants.toy.hidden=16"])
    assert cfg.teams.ants.toy == ToyOptions(hidden=16) and cfg.teams.bugs.model_kwargs() == {"hidden": 8, "std_init": 0.5}
    summary = Experiment(dataclasses.replace(cfg, run_dir=str(tmp_path / "run"))).run()
    assert [p["name"] for p in summary["phases"]] == ["stage1", "stage2"]
    assert 0 <= summary["phases"][-1]["eval"]["eval/ants_win_rate"] <= 1
    ck = torch.load(summary["checkpoint"], weights_only=False)
    assert ck["teams"]["ants"]["arch"] == "toy" and ck["teams"]["ants"]["model_kwargs"]["hidden"] == 16
    model, arch = team_model(ck, "ants")
    assert arch == "toy" and isinstance(model, ToyModel)
    assert json.loads((tmp_path / "run" / "config.json").read_text())["teams"]["ants"]["toy"] == {"hidden": 16, "std_init": 0.5}
    ev = evaluate_checkpoints(summary["checkpoint"], summary["checkpoint"], episodes=2, num_envs=2, video=False)
    assert ev["episodes"] == 2


def test_an_unknown_arch_names_the_registered_ones():
    names = re.escape(str(list(registered_models())))  # whatever is registered (a user's arch too)
    assert {"mat", "mlp"} <= set(registered_models())
    with pytest.raises(ConfigError, match=rf"arch='gru' has no options block.*expected one of {names}"):
        TeamConfig(arch="gru").model_kwargs()
    with pytest.raises(ConfigError, match=rf"teams.ants.arch='gru' unknown; expected one of {names}"):
        compose_config(["teams.ants.arch=gru"])


def test_models_is_a_leaf():
    """eama.models imports nothing from eama outside eama.models but the toolbox eama.utils (the
    checkpoint format is eama.storage.checkpoint's)."""
    for f in sorted((ROOT / "eama" / "models").glob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for n in names:
                assert not (n == "eama" or n.startswith("eama.")) or n.startswith(("eama.models", "eama.utils")), (f.name, n)


# ------------------------------------------------------------------ one source of defaults
def _leaves(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and v:
            out.update(_leaves(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def test_every_default_lives_once():
    """Config() (the dataclass defaults, model options from their options dataclasses) is what the CLI
    composes with no overrides, except for what the default profile's YAML sets on purpose; and that
    YAML sets only values that differ from the defaults (a duplicate would be a second source)."""
    profile = yaml.safe_load((CONF_DIR / "profile" / "authors.yaml").read_text())
    set_by_profile = {k: v for k, v in _leaves(profile).items() if k != "profile"}
    plain, cli = _leaves(Config().to_dict()), _leaves(compose_config([]).to_dict())
    assert set(plain) == set(cli)
    differ = {k for k in plain if plain[k] != cli[k]}
    assert differ == set(set_by_profile), differ ^ set(set_by_profile)
    assert all(cli[k] == v != plain[k] for k, v in set_by_profile.items())
    for name in ("paper", "authors"):  # profiles override only what they change
        prof = _leaves(yaml.safe_load((CONF_DIR / "profile" / f"{name}.yaml").read_text()))
        assert all(plain[k] != v for k, v in prof.items() if k != "profile"), name
    # No per-team model options block is written in the YAML tree outside the profiles and presets:
    # they come from the registry (eama.schema.config.hydra_model_defaults).
    base = yaml.safe_load((CONF_DIR / "config.yaml").read_text())
    assert not set(registered_models()) & set(base["teams"]["ants"])


def test_model_constructor_defaults_are_its_options_defaults():
    import inspect

    from eama.models.registry import model_spec

    for arch in registered_models():
        spec = model_spec(arch)
        params = inspect.signature(spec.cls.__init__).parameters
        opts = dataclasses.asdict(spec.default_options())
        assert list(params)[1:4] == ["obs_dim", "act_dim", "n_agents"], arch
        assert set(opts) <= set(params), (arch, set(opts) - set(params))
        for k, v in opts.items():
            d = params[k].default
            if d is not inspect.Parameter.empty and d is not None:
                assert (list(d) if isinstance(d, tuple) else d) == v, (arch, k, d, v)


# ------------------------------------------------------------------ compatibility
def test_a_stored_old_config_json_loads():
    """A config.json written before `reward` (teams.<team>.stage) and the env section (scenario.env)."""
    path = ROOT / "experiments" / "laptop-2a1b" / "mat-authors-s0" / "config.json"
    old = json.loads(path.read_text())
    assert "stage" in old["teams"]["ants"] and "env" in old["scenario"]  # the old spelling
    cfg = from_dict(old)
    assert cfg.teams.ants.reward == old["teams"]["ants"]["stage"] and cfg.env == {}
    assert cfg.teams.bugs.mat.d_model == old["teams"]["bugs"]["mat"]["d_model"]
    assert [p["name"] for p in cfg.phases()] == ["stage1", "stage2"]
    old["scenario"]["env"] = {"arena__episode_steps": 16, "physics.substeps": 2}
    old["teams"]["bugs"]["stage"] = "stage2"
    cfg = from_dict(old)
    assert cfg.env == {"arena": {"episode_steps": 16}, "physics": {"substeps": 2}} and cfg.teams.bugs.reward == "stage2"
    assert cfg.env_overrides() == {"arena__episode_steps": 16, "physics__substeps": 2}
    from eama.storage.checkpoint import env_overrides
    # Written before revisions: revision 1 of its profile, in the config and in the arena it rebuilds.
    assert cfg.arena_revision == 1
    assert env_overrides({"config": old}) == {"profile": "authors", "revision": 1, "arena__episode_steps": 16,
                                              "physics__substeps": 2}
    # How a run's worlds were stepped is not its game: a Warp-trained checkpoint plays on the C backend here.
    warp = {**old, "scenario": {**old["scenario"], "env": {**old["scenario"]["env"], "physics__backend": "warp",
                                                             "physics__nthread": 8}}}
    assert env_overrides({"config": warp}) == env_overrides({"config": old})
    assert from_dict(cfg.to_dict()).to_dict() == cfg.to_dict()


def test_env_section_is_checked_against_envconfig():
    cfg = compose_config(["+env.arena.episode_steps=200", "+env.physics.substeps=2"])
    assert cfg.env_overrides() == {"arena__episode_steps": 200, "physics__substeps": 2}
    assert compose_config(["+scenario.env.arena__episode_steps=200"]).env == {"arena": {"episode_steps": 200}}  # old spelling
    with pytest.raises(ConfigError, match=r"unknown key 'env.arena.radiuss': ArenaConfig has no field 'radiuss'; "
                                          r"expected one of \['radius'"):
        compose_config(["+env.arena.radiuss=3"])
    with pytest.raises(ConfigError, match=r"env.arenas unknown; expected one of \['ant', 'bug', 'physics', 'arena'"):
        compose_config(["+env.arenas.radius=3"])
    with pytest.raises(ConfigError, match="arena.episode_steps must be an integer >= 1"):
        compose_config(["+env.arena.episode_steps=0"])


# ------------------------------------------------------------------ reward terms
def test_a_registered_toy_reward_term_is_reported_and_summed(restore_registries):
    from eama.envs import make_env, reward_terms
    from eama.envs.rewards import TERMS, reward_term

    @reward_term(scale=0.5, height=2.0)
    def toy_distance(f, height):
        return height * f.xy.norm(dim=-1)

    assert TERMS["toy_distance"].params == {"height": 2.0}
    env = make_env("2a1b", num_envs=2, seed=0, arena__episode_steps=8)
    assert env.cfg.reward("ants")[0]["toy_distance"] == 0.5  # on by its own scale, in every preset
    off = make_env("2a1b", num_envs=1, ants_reward__scales__toy_distance=0.0).cfg.reward("ants")[0]
    assert "toy_distance" not in off  # scale 0: off
    td = env.rand_step(env.reset())
    nxt = td["next"]
    assert ("ants", "info", "reward_toy_distance") in nxt.keys(True, True)  # where every term is reported
    terms = reward_terms(nxt, "ants")
    total = sum(terms.values())
    torch.testing.assert_close(total, nxt["ants", "reward"])
    # by hand: scale 0.5 x height 2.0 x each ant's planar distance from the centre, read from its own
    # observation (indices 0, 1: its torso x, y; the paper's layout), for every ant alive
    alive = nxt["ants", "info", "alive"][..., 0]
    assert alive.all()  # one step after the spawn, inside the ring
    expected = 0.5 * 2.0 * nxt["ants", "observation"][..., 0:2].norm(dim=-1)
    torch.testing.assert_close(terms["toy_distance"][..., 0][alive], expected[alive])
    env.close()


def test_registrations_inside_registries_restored_are_undone_exactly():
    """tests/conftest.py's restore: the toys go, and every registry is as it was, entries and order."""
    import eama.attribution.runner as runner
    from eama.algo import registry as learners
    from eama.algo.ppo import TeamPPO
    from eama.envs import rewards
    from eama.models import registry as models
    from tests.conftest import registries_restored

    def tables():
        models.registered_models(), learners.registered_learners()
        return [list(t.items()) for t in (models.MODELS.entries, learners.LEARNERS.entries, rewards.TERMS, runner.STAGES)]

    before = tables()
    with registries_restored():
        register_model("toy_restored", options=ToyOptions, cls=ToyModel)
        learners.register_learner("toy_restored", type("ToyRestoredPPO", (TeamPPO,), {}))
        rewards.reward_term(name="toy_restored")(lambda f: f.xy.norm(dim=-1))
        runner.register_stage(type("ToyRestored", (runner.Stage,), {"name": "toy_restored", "outputs": ("toy_restored",)}))
        inside = tables()
        assert all(len(i) == len(b) + 1 and i[-1][0] == "toy_restored" for i, b in zip(inside, before))
    assert tables() == before
