"""Offscreen rendering: frame sizes, the ring at the current radius, agent colours, outputs, bad input."""
import math

import imageio.v2 as imageio
import numpy as np
import pytest
from PIL import Image

from eama import render as render_cli
from eama.envs import make_env, render
from tests.envtools import place

W = H = 240


@pytest.fixture(scope="module")
def top_down():
    """2 ants + 1 bug, hand-placed on the x axis near the centre, seen from straight above."""
    env = make_env("2a1b", num_envs=1, seed=0)
    env.reset()
    for g, (x, y) in enumerate([(0.0, 0.0), (1.2, 0.0), (-1.2, 0.0)]):  # Ant0, Ant1, Bug0
        place(env, 0, g, x, y)
    rend = render.ArenaRenderer(env, width=W, height=H, elevation=-90.0)
    yield env, rend
    rend.close()
    env.close()


def _px_per_m(rend) -> float:
    """Pinhole projection of the ground plane seen from `distance` above: (H/2) / (d tan(fovy/2))."""
    return (H / 2) / (rend.camera.distance * math.tan(math.radians(rend.model.vis.global_.fovy) / 2))


def _ring_samples(img, radius_px):
    th = np.linspace(0, 2 * np.pi, 180, endpoint=False)
    rows = np.round(H / 2 - 0.5 + radius_px * np.sin(th)).astype(int)
    cols = np.round(W / 2 - 0.5 + radius_px * np.cos(th)).astype(int)
    return img[rows, cols].astype(int)


def _ring_like(px):
    """The floor is mid grey (all channels < 170); the ring is white to red: some channel > 200."""
    return px.max(-1) > 200


def test_ring_drawn_at_current_radius_with_radius_colour(top_down):
    env, rend = top_down
    ppm = _px_per_m(rend)
    env.step_count[0] = 0  # R = 4.5
    img0 = rend.render()
    env.step_count[0] = 500  # R = 4.5 (1 - 500/1000) = 2.25
    img1 = rend.render()
    env.step_count[0] = 0
    assert img0.shape == (H, W, 3) and img0.dtype == np.uint8
    outer0, inner0 = _ring_samples(img0, 4.5 * ppm), _ring_samples(img0, 2.25 * ppm)
    outer1, inner1 = _ring_samples(img1, 4.5 * ppm), _ring_samples(img1, 2.25 * ppm)
    assert _ring_like(outer0).mean() > 0.9 and _ring_like(inner0).mean() < 0.1
    assert _ring_like(inner1).mean() > 0.9 and _ring_like(outer1).mean() < 0.1
    # Colour: white at R0; half-way to red at R0 / 2 (red stays high, green and blue drop).
    c0, c1 = outer0[_ring_like(outer0)].mean(0), inner1[_ring_like(inner1)].mean(0)
    assert c0.min() > 200 and c0.max() - c0.min() < 30
    assert c1[0] > 200 and c1[1] < c0[1] - 50 and c1[2] < c0[2] - 50
    np.testing.assert_allclose(render.ring_color(2.25, 4.5), (render.RING_START + render.RING_END) / 2)


def test_agents_have_distinct_colours_and_the_sim_model_is_untouched(top_down):
    env, rend = top_down
    colors = render.agent_colors(env)
    assert list(colors) == ["Ant0", "Ant1", "Bug0"]
    assert len(set(colors.values())) == 3
    torso = {a.name: rend.model.geom_rgba[rend.model.body_geomadr[a.torso]][:3] for a in env.world.agents}
    for name, rgb in torso.items():
        np.testing.assert_allclose(rgb, colors[name], atol=1e-6)
    assert not np.allclose(env.world.model.geom_rgba[env.world.model.body_geomadr[env.world.agents[0].torso]][:3],
                           colors["Ant0"])  # recoloured on a copy only
    img = rend.render()
    ppm = _px_per_m(rend)
    for name, x in (("Ant0", 0.0), ("Ant1", 1.2), ("Bug0", -1.2)):
        col = int(round(W / 2 - 0.5 + x * ppm))
        px = img[H // 2 - 1:H // 2 + 2, col - 1:col + 2].reshape(-1, 3).astype(float).mean(0)
        want = np.array(colors[name])
        # The torso pixel's dominant channel is the agent colour's dominant channel.
        assert np.argmax(px) == np.argmax(want), (name, px, want)


@pytest.fixture(scope="module")
def episode():
    env = make_env("2a1b", num_envs=1, seed=1)
    policy = render.make_policy("scripted", env)
    ep = render.render_episode(env, policy, steps=12, every=3, width=96, height=64, progress=False)
    env.close()
    return ep


def test_render_episode_frames(episode):
    assert episode.timesteps == [0, 3, 6, 9, 12]
    assert all(f.shape == (64, 96, 3) and f.dtype == np.uint8 for f in episode.frames)
    np.testing.assert_allclose(episode.radii, [4.5 * (1 - t / 1000) for t in episode.timesteps])
    assert episode.names == ["Ant0", "Ant1", "Bug0"]


def _count_panels(path) -> int:
    """Panels are image runs separated by white gaps along the middle row."""
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    rows = np.where((img < 200).any(-1).sum(1) > img.shape[1] * 0.3)[0]  # rows crossing the pictures
    row = img[rows[len(rows) // 2]]
    dark = (row < 200).any(-1)
    return int(((~dark[:-1]) & dark[1:]).sum() + dark[0])


@pytest.mark.parametrize("panels", [2, 5])
def test_strip_has_requested_panels(tmp_path, episode, panels):
    paths = render.write_outputs(episode, tmp_path / "ep", fps=5, strip_frames=panels, video=False)
    assert paths["strip"] == tmp_path / "ep_strip.png" and paths["strip"].stat().st_size < 300_000
    assert _count_panels(paths["strip"]) == panels


@pytest.mark.parametrize("fmt", ["mp4", "gif"])
def test_video_has_every_frame(tmp_path, episode, fmt):
    paths = render.write_outputs(episode, tmp_path / "ep", fps=5, strip_frames=2, video_format=fmt)
    frames = imageio.mimread(paths["video"])
    assert len(frames) == len(episode.frames)
    assert frames[0].shape[:2] == (64, 96)


def test_strip_indices_uniform():
    assert render.strip_indices(11, 6) == [0, 2, 4, 6, 8, 10]
    with pytest.raises(ValueError, match="only 4 rendered frames"):
        render.strip_indices(4, 6)


def test_bad_arguments():
    with pytest.raises(SystemExit, match="unknown key 'colour'"):
        render_cli.parse_args(["colour=red"])
    with pytest.raises(SystemExit, match="not key=value"):
        render_cli.parse_args(["3a2b"])
    with pytest.raises(SystemExit, match="steps='ten' is not a valid int"):
        render_cli.parse_args(["steps=ten"])
    with pytest.raises(SystemExit, match="unknown policy 'smart'"):
        render_cli.parse_args(["policy=smart"])
    # Checked before anything is rendered (an episode renders for tens of seconds).
    for arg, message in (("every=0", "every=0 must be >= 1"), ("steps=0", "steps=0 must be >= 1"),
                         ("width=0", "width=0 must be >= 16"), ("frames=0", "frames=0 must be >= 1"),
                         ("fps=0", "fps=0 must be >= 1"), ("format=avi", "format='avi' unknown; expected mp4 or gif")):
        with pytest.raises(SystemExit, match=f"render: {arg.split('=')[0]}.*{message.split(' ', 1)[1]}"):
            render_cli.parse_args([arg])
    # another seed or profile is another episode: never the same default folder
    assert render_cli.parse_args(["seed=4", "profile=paper"])["out"] == "outputs/render/3a2b_scripted_paper_s4"
    assert render_cli.parse_args([])["out"] == "outputs/render/3a2b_scripted_authors_s0"
    with pytest.raises(SystemExit, match="unknown scenario '3x2'"):
        render_cli.main(["scenario=3x2"])
    with pytest.raises(SystemExit, match=r"render: unknown arena profile 'isaac'; expected one of \['authors', 'paper'\]"):
        render_cli.main(["profile=isaac"])
    env = make_env("1a1b", num_envs=1)
    with pytest.raises(ValueError, match="width must be an integer >= 16"):
        render.ArenaRenderer(env, width=8, height=64)
    with pytest.raises(ValueError, match="steps must be an integer >= 1"):
        render.render_episode(env, render.make_policy("zero", env), steps=0)
    with pytest.raises(TypeError, match="policy must be a callable"):
        render.render_episode(env, "scripted", steps=2)
    with pytest.raises(ValueError, match="unknown video format 'avi'"):
        render.write_outputs(render.Episode([np.zeros((4, 4, 3), np.uint8)], [0], [4.5], ["Ant0"], {}),
                             "/tmp/x", video_format="avi")


def test_cli_end_to_end(tmp_path, capsys):
    out = tmp_path / "cli"
    paths = render_cli.main(["scenario=1a1b", "steps=4", "every=2", "width=64", "height=48", "frames=3",
                         "policy=random", f"out={out}", "format=gif"])
    assert paths["strip"].exists() and paths["video"].suffix == ".gif"
    assert len(imageio.mimread(paths["video"])) == 3
    # a strip asked longer than the episode's frames: as many panels as there are, said so
    few = render_cli.main(["scenario=1a1b", "steps=4", "every=2", "width=64", "height=48", "frames=6",
                           "policy=zero", f"out={tmp_path / 'few'}", "format=gif"])
    assert "the episode has 3 rendered frames: a strip of 3, not 6" in capsys.readouterr().err
    assert imageio.imread(few["strip"]).shape == imageio.imread(paths["strip"]).shape  # 3 panels, as asked above
