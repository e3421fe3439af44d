"""EpisodeStats (eama.training.episode_stats) on hand-built [B, T] batches: elimination-order metrics, tracked
across batches, physics resets left out."""

import pytest
import torch
from tensordict import TensorDict

from eama.envs import OUTCOME_ANTS, OUTCOME_BUGS, OUTCOME_DRAW
from eama.training.episode_stats import EpisodeStats

SIZES = {"ants": 2, "bugs": 1}
B, T = 3, 5


def _batch(eliminations, dones, start_alive=None, rewards=None):
    """eliminations {(env, s): [(team, agent), ...]} out at step s; dones {(env, s): outcome} (0: a
    physics reset); auto-reset after a done; rewards {team: [B, T]} paid to each of its agents (default 0).
    Returns the batch and the alive state at its end."""
    rewards = rewards or {}
    alive = start_alive or {t: torch.ones(B, n, dtype=torch.bool) for t, n in SIZES.items()}
    pre = {t: torch.zeros(B, T, n, 1, dtype=torch.bool) for t, n in SIZES.items()}
    post = {t: torch.zeros(B, T, n, 1, dtype=torch.bool) for t, n in SIZES.items()}
    done = torch.zeros(B, T, 1, dtype=torch.bool)
    outcome = torch.zeros(B, T, 1, dtype=torch.long)
    for s in range(T):
        for t in SIZES:
            pre[t][:, s, :, 0] = alive[t]
        for (i, step), outs in eliminations.items():
            if step == s:
                for t, a in outs:
                    alive[t][i, a] = False
        for t in SIZES:
            post[t][:, s, :, 0] = alive[t]
        for (i, step), o in dones.items():
            if step == s:
                done[i, s], outcome[i, s] = True, o
                for t in SIZES:
                    alive[t][i] = True
    td = TensorDict({t: TensorDict({"info": TensorDict({"alive": pre[t]}, [B, T, n])}, [B, T, n])
                     for t, n in SIZES.items()}, [B, T])
    td["next"] = TensorDict(
        {**{t: TensorDict({"info": TensorDict({"alive": post[t], "rank": torch.ones(B, T, n, 1)}, [B, T, n]),
                           "reward": torch.as_tensor(rewards.get(t, torch.zeros(B, T)), dtype=torch.float32)[
                               :, :, None, None].expand(B, T, n, 1).clone()}, [B, T, n]) for t, n in SIZES.items()},
         "done": done, "outcome": outcome}, [B, T])
    return td, alive


def _stats():
    stats = EpisodeStats(SIZES, profile="authors")  # the stage-1 probe reads the run's profile
    stats.reset(B)
    return stats


def test_elimination_order_metrics_by_hand():
    stats = _stats()
    # Batch 1 (episode steps in brackets):
    #  env 0: ant 1 out at s=1 [2], the bug at s=3 [4] -> ants win; next episode: ant 0 out at s=4 [1].
    #  env 1: the bug out at s=0 [1] -> ants win; next episode: both ants out at s=4 [4] -> bugs win.
    #  env 2: nobody out, draw at T (s=4) [5].
    d1, alive = _batch({(0, 1): [("ants", 1)], (0, 3): [("bugs", 0)], (0, 4): [("ants", 0)],
                        (1, 0): [("bugs", 0)], (1, 4): [("ants", 0), ("ants", 1)]},
                       {(0, 3): OUTCOME_ANTS, (1, 0): OUTCOME_ANTS, (1, 4): OUTCOME_BUGS, (2, 4): OUTCOME_DRAW})
    m = stats(d1)
    # 4 episodes: first out ants (env 0), bugs (env 1), ants (env 1), none (env 2).
    assert m["collection/first_out_ants"] == pytest.approx(2 / 4)
    assert m["collection/first_out_bugs"] == pytest.approx(1 / 4)
    assert m["collection/first_out_none"] == pytest.approx(1 / 4)
    assert m["collection/ants/first_elimination_step"] == pytest.approx((2 + 4) / 2)
    assert m["collection/bugs/first_elimination_step"] == pytest.approx((4 + 1) / 2)
    # Batch 2:
    #  env 0: (ant 0 already out at [1], last batch) the bug out at s=1 [3] -> ants win.
    #  env 1: ant 0 out at s=0 [1], physics reset at s=2: no game result, left out.
    #  env 2: ant 0 and the bug out together at s=1 [2] -> ants win; both teams were first out.
    d2, _ = _batch({(0, 1): [("bugs", 0)], (1, 0): [("ants", 0)], (2, 1): [("ants", 0), ("bugs", 0)]},
                   {(0, 1): OUTCOME_ANTS, (1, 2): 0, (2, 1): OUTCOME_ANTS}, start_alive=alive)
    m = stats(d2)
    assert m["collection/first_out_ants"] == pytest.approx(2 / 2)
    assert m["collection/first_out_bugs"] == pytest.approx(1 / 2)
    assert m["collection/first_out_none"] == 0.0
    assert m["collection/ants/first_elimination_step"] == pytest.approx((1 + 2) / 2)
    assert m["collection/bugs/first_elimination_step"] == pytest.approx((3 + 2) / 2)
    # the reset episode is no finished episode: counted as a reset, not in the length, rank or outcomes
    assert m["collection/episodes_finished"] == 2.0 and m["collection/physics_resets"] == 1.0
    assert list(stats.recent) == [1, 1, 2, 3, 1, 1]
    # over the last RECENT episodes: 4 ants wins, 1 bugs win, 1 draw of 6
    assert (m["collection/ants_win_rate"], m["collection/bugs_win_rate"], m["collection/draw_rate"]) == \
        pytest.approx((4 / 6, 1 / 6, 1 / 6))


def test_returns_lengths_and_step_rewards_by_hand():
    stats = _stats()
    # Batch 1: env 0 pays the ants 1, 2, 3, 4, 5 and ends at s=4 (ants win): return 15 for each ant.
    # env 1 pays 1 a step and goes on; env 2 loses ant 1 at s=0 and goes on (its reward 0).
    r1 = torch.tensor([[1.0, 2, 3, 4, 5], [1, 1, 1, 1, 1], [0, 0, 0, 0, 0]])
    d1, alive = _batch({(2, 0): [("ants", 1)]}, {(0, 4): OUTCOME_ANTS}, rewards={"ants": r1})
    m = stats(d1)
    assert m["collection/ants/episode_reward"] == pytest.approx(15.0) and m["collection/episode_length"] == 5
    # step reward over live agent-steps: env 0 and 1 10 each (2 ants x 15, 2 x 5), env 2 ant 0's 5 and ant 1's
    # s=0 (alive before the step that put it out), all 0: (30 + 10) / 26
    assert m["collection/ants/reward"] == pytest.approx(40 / 26)
    # Batch 2: env 0 pays 0 and draws at s=4 (length 5); env 1 pays 1 and ends at s=1 (bugs win): its
    # episode spans both batches, 5 + 2 = 7 steps and return 7; env 2 pays 2, a physics reset at s=2.
    r2 = torch.tensor([[0.0] * 5, [1.0] * 5, [2.0] * 5])
    d2, _ = _batch({}, {(0, 4): OUTCOME_DRAW, (1, 1): OUTCOME_BUGS, (2, 2): 0}, start_alive=alive,
                   rewards={"ants": r2})
    m = stats(d2)
    assert m["collection/ants/episode_reward"] == pytest.approx((0 + 7) / 2)  # the reset episode is left out
    assert m["collection/episode_length"] == pytest.approx((5 + 7) / 2) and m["collection/episodes_finished"] == 2
    # live, not reset: env 0 10 steps x 0, env 1 10 x 1, env 2: ant 0 at s=0, 1, 3, 4 and ant 1 (back after
    # the reset) at s=3, 4, x 2: (10 + 12) / 26
    assert m["collection/ants/reward"] == pytest.approx(22 / 26)
    assert list(stats.recent) == [1, 2, 3] and m["collection/draw_rate"] == pytest.approx(1 / 3)


def test_rates_are_over_the_last_recent_episodes():
    from eama.training.episode_stats import RECENT

    assert RECENT == 200
    stats = _stats()
    every_step = [(i, s) for i in range(B) for s in range(T)]  # 15 one-step episodes a batch
    stats(_batch({}, {k: OUTCOME_BUGS for k in every_step})[0])
    for _ in range(13):  # 13 x 15 = 195 ants wins: 210 episodes, the first 10 fall out of the window
        m = stats(_batch({}, {k: OUTCOME_ANTS for k in every_step})[0])
    assert len(stats.recent) == 200
    assert m["collection/ants_win_rate"] == pytest.approx(195 / 200) and m["collection/bugs_win_rate"] == pytest.approx(5 / 200)


def test_curves_of_a_run_without_a_panel_metric_says_so(tmp_path):
    """curves.png of a run whose learner logs no KL (not PPO): every panel drawn, the KL panel says the
    metric is not logged, and matplotlib has no empty legend to warn about."""
    import warnings

    import matplotlib.image as mpimg

    from eama.training.curves import PANELS, plot_curves

    rows = ["epoch,frames,phase,name,value"]
    for epoch in (1, 2, 3):
        rows += [f"{epoch},{4096 * epoch},stage1,collection/ants/reward,{0.1 * epoch}",
                 f"{epoch},{4096 * epoch},stage1,collection/bugs/reward,{-0.1 * epoch}",
                 f"{epoch},{4096 * epoch},stage1,collection/ants_win_rate,0.5",
                 f"{epoch},{4096 * epoch},stage1,collection/episode_length,{300 + epoch}"]
    (tmp_path / "metrics.csv").write_text("\n".join(rows) + "\n")
    import matplotlib.pyplot as plt

    figures = []
    close = plt.close
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plt.close = figures.append  # keep the figure to read it back
        try:
            path = plot_curves(tmp_path)
        finally:
            plt.close = close
    img = mpimg.imread(path)
    assert path.endswith("curves.png") and img.shape[1] > img.shape[0] > 100 and len(PANELS) == 4
    axes = figures[0].axes
    assert [len(ax.lines) for ax in axes] == [2, 1, 1, 0]  # both teams' rewards, the win rate, the length, no KL
    assert [t.get_text() for t in axes[3].texts] == ["not logged by this run"] and axes[3].get_legend() is None
