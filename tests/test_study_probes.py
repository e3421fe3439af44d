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
    assert len(m["collection/ants/probe/stage1_episode_reward_public"]) == len(m["collection/ants/episode_reward"])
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


def test_the_public_accounting_telescopes_across_episodes_worked_by_hand():
    """One world, one ant (its bug left out of the batch): episode 1 goes (3,0) -> (2,0) -> (1,0), episode 2
    (a new spawn) (0,3) -> (0,2.5) -> (0,2). Stage-1 reward 10 (|p_{t-1}|^2 - |p_t|^2) (authors): eama's
    returns 10 (9 - 1) = 80 and 10 (9 - 4) = 50; the public accounting starts episode 2 where episode 1
    ended: 80 and 10 (1 - 4) = -30."""
    import torch
    from tensordict import TensorDict

    from eama.envs.layout import observation_layout
    from eama.evaluation.probes import StageOneProbe, self_xy_index

    dim, (ix, iy) = len(observation_layout(1, 1, "ants", 0)), self_xy_index(1, 1, "ants")
    path = [(3, 0), (2, 0), (1, 0), (0, 3), (0, 2.5), (0, 2)]  # the observed position at each moment
    obs, nxt = torch.zeros(1, 4, 1, dim), torch.zeros(1, 4, 1, dim)
    for t, (a, b) in enumerate([(0, 1), (1, 2), (3, 4), (4, 5)]):  # step t moves the ant from path[a] to path[b]
        obs[0, t, 0, ix], obs[0, t, 0, iy] = path[a]
        nxt[0, t, 0, ix], nxt[0, t, 0, iy] = path[b]
    done = torch.tensor([[False, True, False, True]])[..., None]
    td = TensorDict({"ants": {"observation": obs, "info": {"alive": torch.ones(1, 4, 1, 1, dtype=torch.bool)}},
                     "next": {"ants": {"observation": nxt}, "done": done, "outcome": done.long(),
                              "physics_reset": torch.zeros(1, 4, 1, dtype=torch.bool)}}, batch_size=[1, 4])
    out = StageOneProbe({"ants": 1, "bugs": 1}, num_envs=1, profile="authors")(td)
    assert out["collection/ants/probe/stage1_episode_reward"] == pytest.approx((80 + 50) / 2)
    assert out["collection/ants/probe/stage1_episode_reward_public"] == pytest.approx((80 - 30) / 2)
