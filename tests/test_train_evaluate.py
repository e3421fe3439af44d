"""eama.evaluation.play.play_episodes on scripted episodes: the counted sample does not depend on episode
lengths, and episodes cut short by a physics reset are skipped (and replaced)."""
import pytest

from eama.envs import OUTCOME_ANTS, OUTCOME_DRAW, make_env
from eama.evaluation.play import play_episodes
from tests.envtools import place

T = 4  # episode steps; ring radius 9 (1 - t/T): 2.25 at t=3, still around the hand-placed agents


class Scripted:
    """Zero actions. At each reset everyone is put well inside the ring (a draw at t=T); in env 0 the
    bug then goes outside (ants win at t=1, every episode); env 1's first episode blows up (physics
    reset at t=1)."""

    def __init__(self, env):
        self.env, self.resets = env, [0] * env.batch_size[0]

    def __call__(self, td):
        for i in (td["episode_step"].reshape(-1) == 0).nonzero().flatten().tolist():
            for g, xy in enumerate([(1.5, 0.0), (-1.5, 0.0), (0.0, 1.5)]):
                place(self.env, i, g, *xy)
            if i == 0:
                place(self.env, 0, 2, 12.0, 0.0)
            elif self.resets[i] == 0:
                a = self.env.world.agents[0]
                self.env.sim.state_t[1, self.env.world.qvel_offset + a.qvel] = 1e6
            self.resets[i] += 1
        td.update(self.env.action_spec.zero())
        return td


@pytest.mark.parametrize("episodes, expected", [
    # (env, outcome, length) by hand: env 0 wins in 1 step every episode; env 1's first episode is a
    # physics reset (skipped), its second a draw lasting T. Quota per env: 3 episodes -> 2 + 1.
    (2, [(0, OUTCOME_ANTS, 1), (1, OUTCOME_DRAW, T)]),
    (3, [(0, OUTCOME_ANTS, 1), (1, OUTCOME_DRAW, T), (0, OUTCOME_ANTS, 1)]),
])
def test_short_episodes_do_not_displace_long_ones_and_physics_resets_are_skipped(episodes, expected):
    env = make_env("2a1b", num_envs=2, seed=0, arena__radius=9.0, arena__episode_steps=T, profile="paper")
    try:
        s = play_episodes(env, Scripted(env), episodes)
    finally:
        env.close()
    assert [(r["outcome"], r["length"]) for r in s["results"]] == [(o, n) for _, o, n in expected]
    assert [r["env"] for r in s["results"]] == [i for i, _, _ in expected]
    assert s["episodes"] == episodes and s["physics_resets_skipped"] == 1
    n_ants = sum(o == OUTCOME_ANTS for _, o, _ in expected)
    assert s["ants_win_rate"] == pytest.approx(n_ants / episodes)
    assert s["draw_rate"] == pytest.approx(1 / episodes) and s["bugs_win_rate"] == 0.0
    assert s["ants_win_rate"] + s["bugs_win_rate"] + s["draw_rate"] == pytest.approx(1.0)
    assert s["mean_length"] == pytest.approx(sum(n for _, _, n in expected) / episodes)
    assert "mean_env" not in s and "mean_episode" not in s
