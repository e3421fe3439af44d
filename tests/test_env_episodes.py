"""eama.envs.episodes.play, the one episode loop: hooks, reset=False, early stop."""
import pytest

from eama.envs import make_env
from eama.envs.episodes import play
from eama.envs.gaits import ChasePolicy


def test_play_without_resets_plays_one_episode_per_world_and_calls_the_hooks():
    env = make_env("2a1b", num_envs=3, seed=0, arena__episode_steps=15)
    seen = {"reset": 0, "steps": []}

    def on_reset(td):
        seen["reset"] += 1
        assert (td["episode_step"] == 0).all()

    def on_step(td, k):
        assert (td["next", "episode_step"] <= k).all() and td["next", "ants", "info", "alive"].shape == (3, 2, 1)
        seen["steps"].append(k)

    played = play(env, ChasePolicy(env), reset=False, on_reset=on_reset, on_step=on_step)
    assert seen["reset"] == 1 and seen["steps"] == list(range(1, played.steps + 1))
    assert sorted(r["env"] for r in played.results) == [0, 1, 2] and all(r["episode"] == 0 for r in played.results)
    assert played.steps == max(r["length"] for r in played.results) <= 15
    with pytest.raises(ValueError, match="one episode per world"):
        play(env, ChasePolicy(env), episodes=4, reset=False)


def test_play_stops_when_a_hook_asks_and_counts_quotas_with_resets():
    env = make_env("2a1b", num_envs=2, seed=0, arena__episode_steps=10)
    assert play(env, ChasePolicy(env), on_step=lambda td, k: k == 3).steps == 3
    played = play(env, ChasePolicy(env), episodes=5)
    assert [(r["env"], r["episode"]) for r in played.results] == [(0, 0), (1, 0), (0, 1), (1, 1), (0, 2)]


def test_the_progress_bar_counts_the_episodes_counted(monkeypatch):
    import tqdm

    bars = []

    class Bar:
        def __init__(self, total, **kw):
            self.total, self.n, self.closed = total, 0, False
            bars.append(self)

        def update(self, n):
            self.n += n

        def set_postfix(self, **kw):
            pass

        def close(self):
            self.closed = True

    monkeypatch.setattr(tqdm, "tqdm", Bar)
    env = make_env("2a1b", num_envs=2, seed=0, arena__episode_steps=10)
    played = play(env, ChasePolicy(env), episodes=5, progress="eval")
    (bar,) = bars
    assert bar.total == 5 and bar.n == len(played.results) == 5 and bar.closed
