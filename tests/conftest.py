"""Shared test settings and fixtures: a tiny MAT, a synthetic MAT checkpoint, finished smoke runs.

The fixtures that train or write files are session-scoped and cached: tests that only read a
finished run (evaluation, attribution, checkpoints) share one instead of training their own. A test
that changes a run folder (resume, kills) must train its own."""
import contextlib
import os

import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")
# Two MuJoCo threads share the two cores with torch: keep torch on one.
torch.set_num_threads(1)

# Small model options for smoke trainings (seconds on 2 cores; the architecture, not the size, is tested).
SMALL_MODELS = ("teams.ants.mat.d_model=16", "teams.bugs.mat.d_model=16", "teams.ants.mat.d_ff=32",
                "teams.bugs.mat.d_ff=32", "teams.ants.mlp.hidden=[32]", "teams.bugs.mlp.hidden=[32]")


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


@pytest.fixture
def hydra_compose():
    """Hydra's compose function over conf as `python -m eama.train` sees it: the `team_models` node
    stored first (without it 'team_models' is missing unless some earlier test imported eama.train)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from eama.schema.config import store_hydra_model_defaults
    from eama.schema.defaults import CONF_DIR

    store_hydra_model_defaults()
    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        yield compose
    GlobalHydra.instance().clear()


@pytest.fixture
def tiny_mat():
    """`tiny_mat(obs_dim, act_dim, n_agents, seed=0, **options)`: a seeded MultiAgentTransformer (d_model 16 unless given)."""
    from eama.models.mat import MultiAgentTransformer

    def make(obs_dim: int, act_dim: int, n_agents: int, seed: int = 0, **options):
        torch.manual_seed(seed)
        return MultiAgentTransformer(obs_dim, act_dim, n_agents, **{"d_model": 16, **options})

    return make


@pytest.fixture(scope="session")
def synthetic_ckpt(tmp_path_factory):
    """A synthetic 2a1b MAT ants checkpoint (d_model 8): attribution without a training."""
    from eama.attribution.synthetic import synthetic_checkpoint

    p = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    synthetic_checkpoint(p, scenario="2a1b", d_model=8)
    return p


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory):
    """`smoke_run(*overrides) -> summary`: a finished `experiment=smoke` run with SMALL_MODELS and the
    given overrides, trained once per session and shared. Read it; never write into its folder."""
    from eama.training.experiment import Experiment

    cache: dict[tuple[str, ...], dict] = {}

    def get(*overrides: str) -> dict:
        key = tuple(overrides)
        if key not in cache:
            d = tmp_path_factory.mktemp("smoke") / "run"
            cache[key] = Experiment.from_overrides(["experiment=smoke", f"run_dir={d}", *SMALL_MODELS, *key]).run()
        return cache[key]

    return get


@contextlib.contextmanager
def registries_restored():
    """Whatever is registered inside (a toy model, learner, reward term or attribution stage) is gone
    after it, and nothing else is touched: every registry is put back exactly as it was, order included
    (a model or learner of your own, registered before, stays)."""
    from eama.algo import registry as learners
    from eama.attribution import runner
    from eama.envs import rewards
    from eama.models import registry as models

    models.registered_models(), learners.registered_learners()  # discovered first: a restore keeps the built-ins
    tables = [models.MODELS.entries, learners.LEARNERS.entries, rewards.TERMS, runner.STAGES]
    saved = [dict(t) for t in tables]
    try:
        yield
    finally:
        for table, before in zip(tables, saved):
            table.clear()
            table.update(before)


@pytest.fixture
def restore_registries():
    """The test runs inside `registries_restored()`."""
    with registries_restored():
        yield


@pytest.fixture
def drawn_figures(monkeypatch):
    """The matplotlib figures saved while the test runs, as drawn (before the code under test closes them)."""
    import matplotlib.figure

    drawn, save = [], matplotlib.figure.Figure.savefig

    def keep(fig, *a, **k):
        drawn.append(fig)
        return save(fig, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    return drawn
