"""Hydra groups + dataclass schema: every documented override composes; bad keys/values fail clearly."""
import re
from pathlib import Path

import pytest
from hydra.errors import ConfigCompositionException, MissingConfigException

from eama.models.registry import registered_models
from eama.schema.compose import compose_config
from eama.schema.config import ConfigError

# Every override form documented in docs/training.md and conf/ comments.
DOCUMENTED = [
    [],
    ["experiment=smoke"], ["experiment=laptop"], ["experiment=paper"],
    ["scenario=2a1b"], ["scenario=3a1b"], ["scenario=3a2b"],
    ["scenario.num_ants=4", "scenario.num_bugs=2"],
    ["+scenario.env.arena__episode_steps=200"],
    ["arch=mat"], ["arch=mlp"], ["arch=mat", "teams.bugs.arch=mlp"],
    ["reward=stage1"], ["reward=stage2"], ["reward=composite"],
    ["teams.bugs.curriculum=false", "teams.bugs.reward=composite"],
    ["curriculum=none", "reward=composite"], ["curriculum=two_stage"], ["curriculum.stage1_fraction=0.25"],
    ["algo=ppo", "algo.lr=1e-4"], ["algo.lr_schedule=fixed"], ["algo.value_norm=false", "algo.clip_value=false"],
    ["teams.bugs.frozen=true"], ["teams.ants.mat.d_model=32", "teams.ants.mat.n_heads=2"],
    ["teams.ants.mlp.centralised_critic=true", "teams.ants.mlp.shared_trunk=false", "arch=mlp"],
    ["teams.ants.mlp.centralised_critic=true", "profile=paper", "arch=mlp"],
    ["logger=csv"], ["logger=online"], ["logger=default"],
    ["collector.num_envs=128", "collector.num_workers=2"],
    ["seed=3", "run_dir=/tmp/somewhere", "train.epochs=10"],
    ["profile=paper"], ["profile=authors"], ["profile=paper", "arch=mlp"],
]


@pytest.mark.parametrize("overrides", DOCUMENTED, ids=lambda o: " ".join(o) or "default")
def test_documented_overrides_compose(overrides):
    """Each composes and validates, and each value override lands on its key (a group choice sets several)."""
    import yaml

    cfg = compose_config(overrides)
    assert cfg.validate() is cfg
    for o in overrides:
        key, value = o.split("=", 1)
        key = key.lstrip("+")
        if "." not in key or key.startswith("scenario.env."):  # the old env spelling: test_env_section_...
            continue
        node = cfg
        for part in key.split("."):
            node = node[part] if isinstance(node, dict) else getattr(node, part)
        expected = float(value) if isinstance(node, float) else yaml.safe_load(value)  # YAML reads 1e-4 as text
        assert node == expected, o


def test_defaults_are_the_laptop_two_stage_curriculum_and_table1():
    cfg = compose_config([])
    assert cfg.experiment == "laptop" and cfg.scenario.label == "2a1b"
    assert [p["name"] for p in cfg.phases()] == ["stage1", "stage2"]
    assert cfg.phases()[0]["stages"] == {"ants": "stage1", "bugs": "stage1"}
    a = cfg.algo
    assert (a.lr, a.gamma, a.lmbda, a.clip_epsilon, a.entropy_coeff, a.critic_coeff, a.max_grad_norm,
            a.horizon, a.mini_epochs, a.kl_threshold) == (3e-4, 0.99, 0.95, 0.2, 0.0, 2.0, 1.0, 64, 4, 0.008)
    assert cfg.logger.wandb and cfg.logger.wandb_mode == "offline"
    paper = compose_config(["experiment=paper"])
    assert paper.collector.num_envs == 1024 and paper.frames_per_batch == 65536
    assert [p["epochs"] for p in paper.phases()] == [1000, 1000]


def test_profile_group_sets_the_arena_and_its_mlp_baseline():
    cfg = compose_config([])
    assert cfg.profile == "authors"
    for team in ("ants", "bugs"):  # the authors' rl_games network: one [256, 128, 64] ELU trunk, std 1
        mlp = cfg.team(team).mlp
        assert (mlp.hidden, mlp.shared_trunk, mlp.std_init, mlp.activation) == ([256, 128, 64], True, 1.0, "elu")
    cfg = compose_config(["profile=paper", "arch=mlp"])
    assert cfg.profile == "paper"
    assert (cfg.teams.ants.mlp.hidden, cfg.teams.ants.mlp.shared_trunk, cfg.teams.ants.mlp.std_init) == ([128, 128], False, 0.5)
    # A per-team override still wins over the profile's preset.
    cfg = compose_config(["teams.bugs.mlp.hidden=[64]", "profile=authors"])
    assert cfg.teams.bugs.mlp.hidden == [64] and cfg.teams.ants.mlp.hidden == [256, 128, 64]
    with pytest.raises((ConfigError, ConfigCompositionException, MissingConfigException), match="isaac"):
        compose_config(["profile=isaac"])
    from eama.schema.config import to_config
    with pytest.raises(ConfigError, match="profile='isaac' unknown; expected one of"):
        to_config({**compose_config([]).to_dict(), "profile": "isaac"})  # e.g. a hand-edited checkpoint
    with pytest.raises(ConfigError, match="shared_trunk and centralised_critic exclude each other"):
        compose_config(["arch=mlp", "teams.ants.mlp.centralised_critic=true"])  # the authors' MLP shares its trunk


def test_overrides_mean_what_they_say():
    cfg = compose_config(["arch=mat", "teams.bugs.arch=mlp", "scenario=3a2b"])
    assert (cfg.teams.ants.arch, cfg.teams.bugs.arch, cfg.scenario.label) == ("mat", "mlp", "3a2b")
    cfg = compose_config(["teams.bugs.arch=mlp", "arch=mat"])  # order does not matter
    assert (cfg.teams.ants.arch, cfg.teams.bugs.arch) == ("mat", "mlp")
    cfg = compose_config(["teams.bugs.curriculum=false", "teams.bugs.reward=composite"])
    assert [p["stages"] for p in cfg.phases()] == [{"ants": "stage1", "bugs": "composite"},
                                                   {"ants": "stage2", "bugs": "composite"}]
    # Nobody on the curriculum: one phase, whatever the curriculum group says.
    cfg = compose_config(["reward=composite"])
    assert cfg.phases() == [{"name": "main", "epochs": 800, "stages": {"ants": "composite", "bugs": "composite"}}]
    cfg = compose_config(["reward=composite", "curriculum=none"])
    assert cfg.phases() == [{"name": "main", "epochs": 800, "stages": {"ants": "composite", "bugs": "composite"}}]
    assert compose_config(["scenario.num_ants=4", "scenario.num_bugs=2"]).scenario.label == "4a2b"


@pytest.mark.parametrize("overrides,exc,match", [
    (["scenario=9a9z"], MissingConfigException, "scenario/9a9z"),
    (["arch=gru"], MissingConfigException, "arch/gru"),
    (["reward=stage9"], MissingConfigException, "reward/stage9"),
    (["curriculum=three"], MissingConfigException, "curriculum/three"),
    (["teams.ants.arch=gru"], ConfigError, rf"teams.ants.arch='gru' unknown; expected one of {re.escape(str(list(registered_models())))}"),
    (["teams.bugs.reward=stage9"], ConfigError, "teams.bugs.reward='stage9' unknown"),
    (["scenario.name=3x2"], ConfigError, "unknown scenario '3x2'"),
    (["scenario.num_ants=0"], ConfigError, "needs >= 1 ant"),
    (["collector.num_envs=0"], ConfigError, "collector.num_envs must be >= 1, got 0"),
    (["collector.num_envs=abc"], ConfigError, "num_envs"),
    (["experiment=smoke", "algo.minibatch_size=64"], ConfigError, r"minibatch_size=64 is larger than the batch .*4 x 8 = 32"),
    (["collector.num_envs=6", "collector.num_workers=4"], ConfigError, "must divide"),
    (["algo.lr_schedule=cosine"], ConfigError, "lr_schedule='cosine' unknown"),
    (["teams.ants.colour=red"], ConfigCompositionException, "teams.ants.colour"),
    (["+teams.ants.colour=red"], ConfigError, "colour"),
    (["algo.gamma=1.5"], ConfigError, r"algo.gamma must be in \(0, 1\], got 1.5"),
    (["algo.lmbda=0"], ConfigError, r"algo.lmbda must be in \(0, 1\]"),
    (["algo.kl_threshold=-1"], ConfigError, "algo.kl_threshold must be > 0"),
    (["algo.max_grad_norm=0"], ConfigError, "algo.max_grad_norm must be > 0"),
    (["algo.lr_min=0.1", "algo.lr_max=0.01"], ConfigError, "algo.lr_min=0.1 must not exceed algo.lr_max=0.01"),
    (["algo.critic_coeff=-2"], ConfigError, "algo.critic_coeff must be >= 0"),
    (["algo.entropy_coeff=-0.1"], ConfigError, "algo.entropy_coeff must be >= 0"),
    (["train.checkpoint_every=-1"], ConfigError, "train.checkpoint_every and eval.every must be >= 0"),
    (["eval.every=-5"], ConfigError, "train.checkpoint_every and eval.every must be >= 0"),
    (["teams.ants.mlp.activation=foo"], ConfigError, r"teams.ants.mlp.activation='foo' unknown; expected one of \['elu'"),
    (["teams.bugs.mat.n_heads=0"], ConfigError, "teams.bugs.mat: d_model, n_heads, n_blocks and d_ff must be >= 1"),
    (["teams.ants.mat.std_init=nan"], ConfigError, "teams.ants.mat.std_init must be finite"),
    (["algo.lr=0.05"], ConfigError, r"algo.lr=0.05 lies outside \[algo.lr_min, algo.lr_max\] = \[1e-06, 0.01\]"),
    (["teams.bugs.lr=1e-7"], ConfigError, r"teams.bugs.lr=1e-07 lies outside \[algo.lr_min, algo.lr_max\]"),
    (["logger.print_every=-1"], ConfigError, "logger.print_every must be >= 0"),
    (["teams.bugs.mlp.hidden=[]"], ConfigError, "teams.bugs.mlp.hidden must be a non-empty list"),
    (["device=cuda:99"], ConfigError, r"device='cuda:99': torch .* sees \d+ CUDA device\(s\); use device=cpu"),
    (["device=tpu"], ConfigError, "device='tpu' unknown; expected cpu, cuda or cuda:N"),
    (["+env.physics.backend=jax"], ConfigError, r"physics.backend must be one of \('c', 'warp'\), got 'jax'"),
    (["seed=-1"], ConfigError, r"seed=-1: expected an integer in \[0, 2\*\*32 - 1\]"),
    (["seed=4294967296"], ConfigError, r"seed=4294967296: expected an integer in \[0, 2\*\*32 - 1\]"),
    (["arena_revision=7"], ConfigError, r"arena_revision=7: unknown arena revision 7 of profile 'authors'; expected one of \[1, 2\]"),
    (["profile=paper", "arena_revision=0"], ConfigError, r"unknown arena revision 0 of profile 'paper'"),
])
def test_bad_inputs_fail_clearly(overrides, exc, match):
    with pytest.raises(exc, match=match):
        compose_config(overrides)


YAML_KEY = re.compile(r"^\s*(- )?[A-Za-z_@+/][\w.@/+-]*:")


def uncommented_keys(text: str) -> list[str]:
    """'<line>: <text>' of each YAML key line without a comment (every key of the conf folder has one)."""
    return [f"{i}: {line.strip()}" for i, line in enumerate(text.splitlines(), 1) if YAML_KEY.match(line) and "#" not in line]


def test_every_yaml_key_is_commented():
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    files = sorted((root / "conf").rglob("*.yaml")) + sorted((root / "experiments" / "scripts" / "sweep").glob("*.yaml"))
    assert len(files) >= 15
    missing = [f"{f.relative_to(root)}:{where}" for f in files for where in uncommented_keys(f.read_text())]
    assert not missing, "YAML keys without a comment:\n" + "\n".join(missing)


@pytest.mark.parametrize("sweep", ["arch_ablation", "curriculum_ablation", "laptop_seeds", "smoke_grid"])
def test_sweep_configs_compose(sweep, hydra_compose):
    """experiments/scripts/sweep/*.yaml (used with --config-dir scripts +sweep=NAME): the file composes and every
    value of every swept parameter composes with it."""
    from pathlib import Path

    from eama.schema.config import to_config

    root = Path(__file__).resolve().parent.parent
    extra = [f"+sweep={sweep}", f"hydra.searchpath=[file://{root / 'experiments' / 'scripts'}]"]
    base = hydra_compose("config", overrides=extra, return_hydra_config=True)
    params = dict(base.hydra.sweeper.params)
    assert params
    for key, values in params.items():
        for v in str(values).split(","):
            to_config(hydra_compose("config", overrides=extra + [f"{key}={v}"]))


def test_model_kwargs_belong_to_the_teams_architecture():
    from eama.schema.config import TeamConfig

    assert set(TeamConfig(arch="mat").model_kwargs()) == {"d_model", "n_heads", "n_blocks", "d_ff", "std_init",
                                                            "obs_norm"}
    assert "shared_trunk" in TeamConfig(arch="mlp").model_kwargs()
    with pytest.raises(ConfigError, match="arch='gru' has no options block"):
        TeamConfig(arch="gru").model_kwargs()


def test_the_4x_budget_arm_is_the_laptop_job_with_four_times_its_epochs():
    """experiment=laptop4x (the campaign's budget arm) changes the epochs and the name only."""
    import dataclasses

    from eama.schema.compose import compose_config

    one, four = (dataclasses.asdict(compose_config([f"experiment={e}", "scenario=3a2b"])) for e in ("laptop", "laptop4x"))
    assert four["train"]["epochs"] == 4 * one["train"]["epochs"] and four["experiment"] == "laptop4x"
    four["train"]["epochs"], four["experiment"] = one["train"]["epochs"], one["experiment"]
    four["study"], one["study"] = None, None  # the default study root follows the experiment's name
    assert four == one


def test_every_default_of_the_typed_config_is_read_from_conf():
    """YAML is the one source of defaults: every field of eama/schema's dataclasses takes its default
    from conf/ (eama.schema.defaults), a nested section, or, for the model options, the options
    dataclass beside each model; no literal default is written twice."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "eama" / "schema"
    literal = []
    for path in (root / "sections.py", root / "config.py"):
        for cls in ast.parse(path.read_text()).body:
            if not (isinstance(cls, ast.ClassDef) and any(getattr(d, "id", "") == "dataclass" for d in cls.decorator_list)):
                continue
            for f in cls.body:
                if not isinstance(f, ast.AnnAssign) or f.value is None:
                    continue
                v = f.value
                call = v.func.id if isinstance(v, ast.Call) and isinstance(v.func, ast.Name) else None
                factory = next((k.value for k in getattr(v, "keywords", []) if k.arg == "default_factory"), None)
                ok = call == "default" or (call == "field" and factory is not None and (
                    (isinstance(factory, ast.Call) and getattr(factory.func, "id", "") == "defaults_of")
                    or (isinstance(factory, ast.Name) and factory.id.endswith("Config"))
                    or (isinstance(factory, ast.Name) and factory.id == "default_model_options")))
                if not ok:
                    literal.append(f"{path.name}:{f.lineno} {cls.name}.{f.target.id}")
    assert literal == [], literal


def test_the_defaults_loader_reads_conf_as_hydra_composes_it(hydra_compose):
    """eama.schema.defaults merges conf/config.yaml and its group files itself (no Hydra at import);
    Hydra's own composition without the profile and experiment presets gives the same values."""
    from omegaconf import OmegaConf

    from eama.schema.defaults import base_defaults

    composed = OmegaConf.to_container(hydra_compose("config", overrides=["~profile", "~experiment"]), resolve=False)
    composed.pop("hydra", None)
    for team in ("ants", "bugs"):  # the generated team_models blocks (each arch's options dataclass)
        composed["teams"][team] = {k: v for k, v in composed["teams"][team].items() if not isinstance(v, dict)}
    assert composed == base_defaults()


def test_a_stored_gpu_run_reads_back_on_a_cpu_machine_but_does_not_run_here():
    """from_dict (reports, cross-play, sweeps reading config.json) leaves out what only the machine decides;
    a run built from it (Experiment validates again) is refused with the device line."""
    import torch

    from eama.schema.config import from_dict

    stored = compose_config(["experiment=smoke"]).to_dict()
    stored["device"] = "cuda"
    cfg = from_dict(stored)
    assert cfg.device == "cuda" and cfg.to_dict() == stored
    if not torch.cuda.is_available():
        with pytest.raises(ConfigError, match=r"^invalid configuration: device='cuda': torch .* sees 0 CUDA device"):
            cfg.validate()
    stored["device"] = "tpu"  # what no machine could run is still an error
    with pytest.raises(ConfigError, match=r"device='tpu' unknown; expected cpu, cuda or cuda:N"):
        from_dict(stored)


@pytest.mark.parametrize("override, message", [
    ("+env.physics=3", "invalid configuration: env.physics must be a mapping of its fields, got 3"),
    ("teams.ants.mat.d_model=abc", "invalid configuration: teams.ants.mat: Value 'abc' of type 'str' could not be "
                                   "converted to Integer (key teams.ants.mat.d_model)")])
def test_bad_sections_and_model_options_are_one_line_errors(override, message):
    with pytest.raises(ConfigError) as err:
        compose_config([override])
    assert str(err.value) == message


def test_another_checkouts_configuration_is_refused(tmp_path):
    """A checkout keeps conf/ beside eama/ and a wheel ships eama/conf; a conf/ anywhere else belongs to
    another checkout (a second worktree run with the first one's editable install) and is named."""
    from eama.schema.defaults import CONF_DIR, conf_dir_problem

    here = tmp_path / "wt" / "eama"
    assert conf_dir_problem(here, tmp_path / "wt" / "conf") is None  # a checkout
    assert conf_dir_problem(here, here / "conf") is None  # a wheel
    problem = conf_dir_problem(here, tmp_path / "main" / "conf")
    assert problem.startswith(f"eama at {tmp_path / 'wt'} would read its configuration from {tmp_path / 'main' / 'conf'}, "
                              "another checkout's") and "make install there" in problem and "\n" not in problem
    assert conf_dir_problem(Path(__file__).resolve().parents[1] / "eama", CONF_DIR) is None  # this one's
