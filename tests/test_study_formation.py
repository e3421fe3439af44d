"""Formation metrics on hand-built configurations (eama/evaluation/formation.py, docs/formation.md)."""
import math

import numpy as np
import pytest

from eama.envs import make_env
from eama.evaluation.formation import (
    ContactDetector,
    FormationRecorder,
    collinearity,
    contact_counts,
    encirclement,
    joint_pushes,
    pairwise_spacing,
)
from tests.envtools import place


def ring(center, radius, degrees):
    return np.array([[center[0] + radius * math.cos(math.radians(d)), center[1] + radius * math.sin(math.radians(d))]
                     for d in degrees])


def test_encirclement_is_one_minus_the_largest_gap():
    bug = np.array([[1.0, -2.0]])
    assert encirclement(ring(bug[0], 1.0, [0, 120, 240]), None, bug)[0] == pytest.approx(2 / 3)  # gaps 120 each
    assert encirclement(ring(bug[0], 1.0, [0, 180]), None, bug)[0] == pytest.approx(1 / 2)
    assert encirclement(ring(bug[0], 1.0, [0, 120]), None, bug)[0] == pytest.approx(1 / 3)  # gap 240 left
    assert encirclement(ring(bug[0], 1.0, [10, 100, 190, 280]), None, bug)[0] == pytest.approx(3 / 4)
    assert encirclement(ring(bug[0], 1.0, [350, 10]), None, bug)[0] == pytest.approx(20 / 360)  # across 0 degrees
    assert encirclement(ring(bug[0], 1.0, [0]), None, bug)[0] == 0.0  # one ant encircles nothing
    # Far ants (beyond `near`) and dead ants do not count; a dead bug has no coverage.
    ants = np.concatenate([ring(bug[0], 1.0, [0, 180]), ring(bug[0], 3.0, [90])])
    assert encirclement(ants, None, bug)[0] == pytest.approx(1 / 2)
    assert encirclement(ants, [True, False, True], bug)[0] == 0.0
    assert encirclement(ants, None, bug, near=4.0)[0] == pytest.approx(1 - 180 / 360)  # 0, 90, 180: gap 180
    assert np.isnan(encirclement(ants, None, bug, bugs_alive=[False])[0])
    # Two bugs at once, batched over worlds: [B=2, n=2].
    b2 = np.array([[[0.0, 0.0], [10.0, 0.0]]] * 2)
    a2 = np.stack([ring((0, 0), 1.0, [0, 120, 240]), ring((10, 0), 1.0, [0, 90, 180])])
    got = encirclement(a2, None, b2)
    assert got[0] == pytest.approx([2 / 3, 0.0]) and got[1] == pytest.approx([0.0, 1 / 2])


def test_collinearity_and_spacing_by_hand():
    line = np.array([[0.0, 0.0], [1.0, 1.0], [3.0, 3.0]])
    assert collinearity(line) == pytest.approx(1.0)
    tri = ring((2, 5), 1.0, [0, 120, 240])
    assert collinearity(tri) == pytest.approx(0.0, abs=1e-12)  # isotropic: lambda_min = lambda_max
    rect = np.array([[2.0, 1.0], [-2.0, 1.0], [2.0, -1.0], [-2.0, -1.0]])  # variances 4 and 1
    assert collinearity(rect) == pytest.approx(1 - 1 / 4)
    rot = rect @ np.array([[math.cos(0.7), -math.sin(0.7)], [math.sin(0.7), math.cos(0.7)]])
    assert collinearity(rot) == pytest.approx(0.75)  # rotation invariant
    assert np.isnan(collinearity(line[:2]))  # two points are always a line: undefined
    assert np.isnan(collinearity(line, [True, True, False]))
    assert np.isnan(collinearity(np.zeros((3, 2))))  # all on one point
    assert pairwise_spacing(tri) == pytest.approx(math.sqrt(3))  # side of an equilateral triangle in a unit circle
    assert pairwise_spacing(line) == pytest.approx((math.sqrt(2) + 3 * math.sqrt(2) + 2 * math.sqrt(2)) / 3)
    assert pairwise_spacing(line, [True, False, True]) == pytest.approx(3 * math.sqrt(2))
    assert np.isnan(pairwise_spacing(line, [True, False, False]))
    assert collinearity(np.stack([line, tri])) == pytest.approx([1.0, 0.0], abs=1e-12)  # batched


def test_contacts_and_joint_pushes_from_arrays():
    c = np.array([[True, False], [True, True], [False, True]])  # ants x bugs
    assert contact_counts(c).tolist() == [2, 2]
    assert contact_counts(c, [True, False, True]).tolist() == [1, 1]
    bug, nxt = np.array([[1.0, 0.0], [0.0, 2.0]]), np.array([[1.5, 0.0], [0.0, 1.9]])  # bug 0 out, bug 1 in
    assert joint_pushes(c, None, None, bug, nxt).tolist() == [True, False]
    assert joint_pushes(c, [True, False, True], None, bug, nxt).tolist() == [False, False]  # one ant left touching
    assert joint_pushes(c, None, [False, True], bug, nxt).tolist() == [False, False]


def test_contact_counts_one_ant_multi_contact_two_and_dead_agents_none():
    from eama.evaluation.formation import step_metrics

    xy = np.zeros((3, 3, 2))  # 3 worlds, 3 ants; geometry does not enter these two metrics
    bugs = np.zeros((3, 2, 2))
    c = np.zeros((3, 3, 2), dtype=bool)
    c[0, 1, 0] = True  # world 0: one ant on bug 0
    c[1, 0, 1] = c[1, 2, 1] = True  # world 1: two ants on bug 1
    c[2, 0, 0] = c[2, 1, 0] = True  # world 2: two ants on bug 0, which is out of play
    bugs_alive = np.array([[True, True], [True, True], [False, True]])
    m = step_metrics(xy, np.ones((3, 3), bool), bugs, bugs_alive, c, bugs)
    assert m["contact"].tolist() == [1.0, 1.0, 0.0] and m["multi_contact"].tolist() == [0.0, 1.0, 0.0]
    ants_alive = np.array([[True, False, True], [True, True, True], [True, True, True]])  # world 0's toucher is out
    assert step_metrics(xy, ants_alive, bugs, bugs_alive, c, bugs)["contact"].tolist() == [0.0, 1.0, 0.0]


def scripted_episode_env():
    # The paper profile's bodies: the distances below are placed against their reach (bug 0.73 m).
    env = make_env("3a1b", num_envs=1, seed=0, arena__radius=9.0, arena__episode_steps=3, profile="paper")

    def policy(td):
        if int(td["episode_step"].reshape(-1)[0]) == 0:
            # Bug at the centre, Ant0 and Ant1 touching it on either side (legs overlap at 0.7 m), Ant2 3 m off.
            for g, xy in ((3, (0.0, 0.0)), (0, (0.7, 0.0)), (1, (-0.7, 0.0)), (2, (0.0, 3.0))):
                place(env, 0, g, *xy)
            td.update(env.observe().exclude("episode_step"))
        td.update(env.action_spec.zero())
        return td

    return env, policy


def test_contacts_from_mujoco_in_hand_placed_states():
    env, _ = scripted_episode_env()
    try:
        det = ContactDetector(env.world)
        for g, xy in ((3, (0.0, 0.0)), (0, (0.7, 0.0)), (1, (-0.7, 0.0)), (2, (0.0, 3.0))):
            place(env, 0, g, *xy)
        s = env.sim.state_t[0].numpy()
        assert det.contacts(s, prefilter=False)[:, 0].tolist() == [True, True, False]
        assert (det.contacts(s) == det.contacts(s, prefilter=False)).all()
        place(env, 0, 0, 1.4, 0.0)  # out of reach
        assert det.contacts(env.sim.state_t[0].numpy())[:, 0].tolist() == [False, True, False]
        place(env, 0, 1, -6.0, 0.0)
        s = env.sim.state_t[0].numpy()
        assert not det.contacts(s, prefilter=False).any() and not det.contacts(s).any()
        place(env, 0, 0, 7.0, 0.0)
        place(env, 0, 2, 0.0, 7.0)
        assert not det.may_touch(env.sim.state_t[0].numpy())  # every ant beyond reach: no collision pass at all
    finally:
        env.close()


def test_recorder_measures_the_episodes_play_episodes_counts():
    from eama.evaluation.play import play_episodes

    env, policy = scripted_episode_env()
    try:
        rec = FormationRecorder(env, keep_series=True)
        s = play_episodes(rec, policy, 2)
    finally:
        env.close()
    assert s["episodes"] == 2 and len(rec.counted(s["results"])) == 2
    series = rec.series()
    t, cov = series["coverage"]
    assert t[0] == 0 and len(t) == 3  # env 0's first episode: steps 0, 1, 2
    # Step 0 is the hand-built configuration: two ants on either side within 1.5 m, one 3 m away.
    assert cov[0] == pytest.approx(0.5)
    assert series["spacing"][1][0] == pytest.approx((1.4 + 2 * math.hypot(0.7, 3.0)) / 3, rel=1e-6)
    assert series["collinearity"][1][0] == pytest.approx(1 - (2 * 0.49 / 3) / 2, rel=1e-5)
    assert series["multi_contact"][1][0] == 1.0 and series["contact"][1][0] == 1.0
    # Two accumulators agree: env 0's first episode record (running sums) is the mean of its per-step series,
    # and the summary is the mean over the counted episodes' records.
    recs = rec.counted(s["results"])
    first = next(r for res, r in zip(s["results"], recs) if res["env"] == 0 and res["episode"] == 0)
    for k, (_, values) in series.items():
        v = np.asarray(values)
        assert first[k] == pytest.approx(np.nanmean(v) if (~np.isnan(v)).any() else float("nan"), nan_ok=True), k
    summary = rec.summary(s["results"])
    assert summary["eval/formation/episodes"] == 2.0
    for k in series:
        vals = [r[k] for r in recs if not math.isnan(r[k])]
        assert summary[f"eval/formation/{k}"] == pytest.approx(sum(vals) / len(vals)), k


def test_recorder_leaves_out_an_episode_cut_short_by_a_physics_reset():
    """Env 0's first episode diverges on its second step (a NaN velocity): the recorder keeps its record
    (2 steps) but marks it not counted, play_episodes skips and replays it, and counted() pairs each
    counted result with the record of the episode that was really played (not the skipped one)."""
    from eama.evaluation.play import play_episodes

    env, scripted = scripted_episode_env()
    poisoned = []

    def policy(td):
        td = scripted(td)
        if not poisoned and int(td["episode_step"].reshape(-1)[0]) == 1:
            env.sim.state_t[0, env.world.qvel_offset + 2] = float("nan")
            poisoned.append(True)
        return td

    try:
        rec = FormationRecorder(env)
        s = play_episodes(rec, policy, 2)
    finally:
        env.close()
    assert s["physics_resets_skipped"] == 1 and s["episodes"] == 2
    eps = rec.episodes[0]
    assert [e["counted"] for e in eps] == [False, True, True]
    assert [e["steps"] for e in eps] == [2, 3, 3]  # the cut-short episode ended on the step that diverged
    assert [r["episode"] for r in s["results"]] == [0, 1]  # indices among env 0's counted episodes
    assert rec.counted(s["results"]) == eps[1:]
    assert rec.summary(s["results"])["eval/formation/episodes"] == 2.0


def test_render_strip_draws_metric_series_below(tmp_path):
    from PIL import Image

    from eama.envs.render import Episode, write_strip

    ep = Episode(frames=[np.zeros((60, 80, 3), np.uint8)] * 4, timesteps=[0, 4, 8, 12], radii=[4, 3, 2, 1],
                 names=["Ant0", "Bug0"], colors={"Ant0": (1, 0, 0), "Bug0": (0, 0, 1)})
    plain = write_strip(ep, tmp_path / "plain.png", panels=4)
    series = {"coverage": ([0, 1, 2, 3, 12], [0.0, 0.5, 0.5, 1.0, 0.2]), "spacing": ([0, 12], [3.0, 1.0])}
    with_series = write_strip(ep, tmp_path / "series.png", panels=4, series=series)
    h0, h1 = Image.open(plain).size[1], Image.open(with_series).size[1]
    assert h1 > h0 + 100  # two rows of 0.75 inch at 100 dpi
