"""experiments/scripts/plot_curves.py on the committed revision-2 runs: runs of two budgets, each group one
colour in every panel (a metric only some runs log included), both budgets' stage boundaries marked."""
import importlib.util
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "experiments" / "scripts" / "plot_curves.py"


def _script():
    spec = importlib.util.spec_from_file_location("plot_curves", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_two_budgets_keep_their_colours_and_both_stage_boundaries_are_marked(tmp_path):
    mod = _script()
    runs = [ROOT / "experiments/laptop-r2/runs/3a2b/mat-cur_vs_mat-cur-s0",
            ROOT / "experiments/laptop-r2-4x/runs/3a2b/mat-cur_vs_mat-cur-s0"]
    # the campaigns' budgets (their READMEs): 400 stage-1 epochs of 800, 1,600 of 3,200
    assert mod._stage_boundaries(runs) == [400, 1600]
    out = tmp_path / "c.png"
    metrics = ["collection/ants/probe/stage1_episode_reward", "collection/ants/probe/stage1_episode_reward_public"]
    fig = mod.main([*map(str, runs), "--group", "train.epochs", "--metrics", *metrics, "--out", str(out)])
    assert out.stat().st_size > 0
    first, second = fig.axes
    colour = {ln.get_label(): ln.get_color() for ln in first.get_lines() if not ln.get_label().startswith("_")}
    assert sorted(colour) == ["epochs=3200 (n=1)", "epochs=800 (n=1)"]
    later = {ln.get_label(): ln.get_color() for ln in second.get_lines() if not ln.get_label().startswith("_")}
    assert later == {"epochs=3200 (n=1)": colour["epochs=3200 (n=1)"]}  # the 1x run predates the public sum
    assert sorted(ln.get_xdata()[0] for ln in first.get_lines() if ln.get_label().startswith("_")) == [400, 1600]


def test_a_key_a_run_does_not_set_groups_it_as_default():
    """The servo-bound arm's runs set env.ant.max_torque, the default arena's do not (config.json's env holds
    the overrides only): grouped by it, the latter are "default", not a KeyError."""
    mod = _script()
    bound = ROOT / "experiments/laptop-r2-gear_bound/runs/3a2b/mat-cur_vs_mat-cur-s0"
    plain = ROOT / "experiments/laptop-r2/runs/3a2b/mat-cur_vs_mat-cur-s0"
    assert mod._config_value(bound, "env.ant.max_torque") == 15.0
    assert mod._config_value(plain, "env.ant.max_torque") == "default"
    assert mod._config_value(plain, "teams.ants.arch") == "mat"
