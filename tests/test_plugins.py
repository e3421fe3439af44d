"""Plugins (eama/utils/plugins.py): outside code on a temporary sys.path, named on the command line
(`plugins=[...]`) or as an installed entry point, registers an architecture and a team learner
that `python -m eama.train` trains with, and that a resume or an evaluation finds again once it is
named; a checkpoint or config that names a module never imports it."""
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from eama.schema.compose import compose_config
from eama.schema.config import ConfigError
from eama.storage.checkpoint import CheckpointError, load_checkpoint, team_model
from eama.training.experiment import Experiment
from eama.utils import plugins

ROOT = Path(__file__).resolve().parent.parent

TOY = '''
from eama.algo.ppo import TeamPPO
from eama.algo.registry import register_learner
from eama.models.registry import register_model
from tests.toys import ToyModel, ToyOptions

register_model("{arch}", options=ToyOptions, cls=ToyModel)


@register_learner("{learner}")
class Learner(TeamPPO):
    pass
'''


@pytest.fixture
def plugin_dir(tmp_path, monkeypatch, restore_registries):
    """A folder on sys.path for toy plugin modules; what they register and the modules themselves are
    gone after the test (the registries restored exactly, the modules out of sys.modules)."""
    folder = tmp_path / "plugins"
    folder.mkdir()
    monkeypatch.syspath_prepend(str(folder))
    yield folder
    for f in folder.glob("*.py"):
        sys.modules.pop(f.stem, None)


def test_a_plugin_named_on_the_command_line_trains_resumes_and_evaluates(plugin_dir, tmp_path):
    (plugin_dir / "toy_cli_plugin.py").write_text(TOY.format(arch="toy_cli_arch", learner="toy_cli_ppo"))
    run = tmp_path / "r"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(plugin_dir), os.environ.get("PYTHONPATH", "")])}
    r = subprocess.run([sys.executable, "-m", "eama.train", "experiment=smoke", "plugins=[toy_cli_plugin]",
                        "teams.ants.arch=toy_cli_arch", "teams.bugs.arch=toy_cli_arch", "teams.ants.toy_cli_arch.hidden=16",
                        "algo.name=toy_cli_ppo", f"run_dir={run}"], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    ck = load_checkpoint(run)
    assert ck["config"]["plugins"] == ["toy_cli_plugin"] and ck["config"]["algo"]["name"] == "toy_cli_ppo"
    assert ck["teams"]["ants"]["arch"] == "toy_cli_arch" and ck["teams"]["ants"]["model_kwargs"]["hidden"] == 16
    # This process has not imported the plugin, and a checkpoint naming it does not import it: it says so.
    assert "toy_cli_plugin" not in sys.modules
    refusal = (r"checkpoint '.*last\.pt' was made with plugin module\(s\) toy_cli_plugin, not imported here \(a stored "
               r"file never imports code\); pass plugins=\[toy_cli_plugin\] if you trust them")
    with pytest.raises(CheckpointError, match=refusal):
        team_model(ck, "ants")
    with pytest.raises(ConfigError, match=refusal):
        Experiment.from_overrides([f"resume={run}"])
    assert "toy_cli_plugin" not in sys.modules
    # The command line names it, and the evaluation plays (a subprocess: a fresh interpreter, as a user's).
    r = subprocess.run([sys.executable, "-m", "eama.evaluate", f"checkpoint={run}", "episodes=2", "num_envs=2",
                        "plugins=[toy_cli_plugin]"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and '"episodes": 2' in r.stdout, r.stderr[-2000:]
    r = subprocess.run([sys.executable, "-m", "eama.evaluate", f"checkpoint={run}", "episodes=2", "num_envs=2"],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 1 and "pass plugins=[toy_cli_plugin] if you trust them" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    from eama.analysis.crossplay import CrossplayError, load_policies  # cross-play says it the same way

    with pytest.raises(CrossplayError, match=r"pass plugins=\[toy_cli_plugin\] if you trust them"):
        load_policies([run])
    plugins.load_plugins(["toy_cli_plugin"])  # what plugins=[...] does in a command
    model, arch = team_model(ck, "ants")
    assert arch == "toy_cli_arch" and type(model).__name__ == "ToyModel"
    assert torch.equal(model.state_dict()["mu.weight"], ck["teams"]["ants"]["model_state"]["mu.weight"])
    resumed = Experiment.from_overrides([f"resume={run}", "plugins=[toy_cli_plugin]"])
    try:
        assert {type(lr).__module__ for lr in resumed.trainers.values()} == {"toy_cli_plugin"}
    finally:
        resumed.close()


def test_an_installed_entry_point_registers_without_naming_it(plugin_dir, monkeypatch):
    (plugin_dir / "toy_ep_plugin.py").write_text(TOY.format(arch="toy_ep_arch", learner="toy_ep_ppo"))
    dist = plugin_dir / "toy_ep_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-ep-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(f"[{plugins.ENTRY_POINT_GROUP}]\ntoy = toy_ep_plugin\n")
    monkeypatch.setattr(plugins, "_ENTRY_POINTS_LOADED", True)  # as if read before the package was installed
    with pytest.raises(ConfigError, match="teams.ants.arch='toy_ep_arch' unknown"):
        compose_config(["teams.ants.arch=toy_ep_arch"])
    monkeypatch.setattr(plugins, "_ENTRY_POINTS_LOADED", False)  # a process started after the install
    cfg = compose_config(["teams.ants.arch=toy_ep_arch", "teams.ants.toy_ep_arch.hidden=4", "algo.name=toy_ep_ppo"])
    assert cfg.teams.ants.model_kwargs() == {"hidden": 4, "std_init": 0.5} and cfg.plugins == []
    assert "toy_ep_plugin" in sys.modules


def test_a_bad_plugin_is_a_one_line_error(plugin_dir):
    (plugin_dir / "toy_broken_plugin.py").write_text("raise RuntimeError('boom')\n")
    cases = [("plugins=[no_such_plugin_mod]", r"plugins=\['no_such_plugin_mod'\]: cannot import 'no_such_plugin_mod' "
                                              r"\(No module named 'no_such_plugin_mod'\); expected an importable module name"),
             ("plugins=[toy_broken_plugin]", r"module 'toy_broken_plugin' failed on import: RuntimeError: boom"),
             ("plugins=5", r"plugins=5: expected a list of module names, e.g. plugins=\[my_pkg.my_arch\]"),
             ("plugins=[", r"'plugins=\[': expected plugins=\[module, ...\]")]
    for arg, message in cases:
        with pytest.raises(ConfigError, match=message) as err:
            compose_config([arg])
        assert "\n" not in str(err.value)
    # the command line's own check, before Hydra composes anything
    r = subprocess.run([sys.executable, "-m", "eama.train", "experiment=smoke", "plugins=[no_such_plugin_mod]"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert (r.returncode, r.stdout) == (1, "")
    assert r.stderr.strip() == ("eama.train: plugins=['no_such_plugin_mod']: cannot import 'no_such_plugin_mod' (No module "
                                "named 'no_such_plugin_mod'); expected an importable module name (on sys.path, e.g. "
                                "through PYTHONPATH, or installed)")


def test_a_stored_file_naming_a_module_runs_none_of_its_code(plugin_dir, tmp_path):
    """A checkpoint or config.json one is handed names a module with side effects on import (here: it
    writes a file); reading the file, building its models or its config imports nothing."""
    marker = tmp_path / "ran"
    (plugin_dir / "toy_side_effect.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    ck = {"_path": "handed.pt", "config": {"plugins": ["toy_side_effect"]},
          "teams": {"ants": {"arch": "mlp", "model_kwargs": {}, "model_state": {}}}}
    with pytest.raises(CheckpointError, match=r"checkpoint 'handed.pt' was made with plugin module\(s\) toy_side_effect"):
        team_model(ck, "ants")
    from eama.schema.config import from_dict

    with pytest.raises(ConfigError, match=r"its config.json was made with plugin module\(s\) toy_side_effect, not imported"):
        from_dict({"plugins": ["toy_side_effect"]}, "its config.json")
    assert not marker.exists() and "toy_side_effect" not in sys.modules
