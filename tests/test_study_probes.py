"""The stage-1 reward probe (eama/evaluation/probes.py) equals the env's stage-1 reward where the team is paid it."""
import pytest

from eama.storage.metrics_log import read_metrics
from eama.training.experiment import Experiment

SMALL = ["teams.ants.mlp.hidden=[32]", "teams.bugs.mlp.hidden=[32]", "arch=mlp", "eval.episodes=0"]


@pytest.mark.parametrize("profile, term", [("authors", "center_progress_sq"), ("paper", "center_progress")])
def test_probe_is_the_stage1_reward_for_curriculum_teams_and_measured_for_the_others(tmp_path, profile, term):
    exp = Experiment.from_overrides(["experiment=smoke", f"run_dir={tmp_path / 'r'}", *SMALL, "train.epochs=3",
                                     "teams.bugs.curriculum=false", "teams.bugs.reward=composite", f"profile={profile}"])
    exp.run()
    m = read_metrics(tmp_path / "r", "stage1")
    assert len(m["collection/ants/reward"]) == 2  # epochs 1, 2 of stage 1 (3 epochs, stage1_fraction 0.5 -> 2)
    assert len(m["collection/ants/probe/stage1_reward"]) == 2  # zip below compares them all
    assert len(m["collection/ants/episode_reward"]) == len(m["collection/ants/probe/stage1_episode_reward"]) >= 1
    for (e, paid), (e2, probe) in zip(m["collection/ants/reward"], m["collection/ants/probe/stage1_reward"]):
        assert e == e2 and probe == pytest.approx(paid, rel=1e-4, abs=1e-6)
    for (e, paid), (e2, probe) in zip(m["collection/ants/episode_reward"],
                                      m["collection/ants/probe/stage1_episode_reward"]):
        assert e == e2 and probe == pytest.approx(paid, rel=1e-3, abs=1e-5)
    # The composite bugs are never paid the stage-1 term, but the probe measures it for them.
    assert f"collection/ants/reward/{term}" in m  # the profile's own stage-1 term
    assert f"collection/bugs/reward/{term}" not in m and "collection/bugs/reward/center" in m
    assert len(m["collection/bugs/probe/stage1_reward"]) == 2
    assert any(v != 0 for _, v in m["collection/bugs/probe/stage1_reward"])
