"""EpisodeStats (eama.episode_stats) on hand-built [B, T] batches: elimination-order metrics, tracked
across batches, physics resets left out."""

import pytest
import torch
from tensordict import TensorDict

from eama.envs import OUTCOME_ANTS, OUTCOME_BUGS, OUTCOME_DRAW
from eama.episode_stats import EpisodeStats

SIZES = {"ants": 2, "bugs": 1}
B, T = 3, 5


def _batch(eliminations, dones, start_alive=None):
    """eliminations {(env, s): [(team, agent), ...]} out at step s; dones {(env, s): outcome} (0: a
    physics reset); auto-reset after a done. Returns the batch and the alive state at its end."""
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
                           "reward": torch.zeros(B, T, n, 1)}, [B, T, n]) for t, n in SIZES.items()},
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
