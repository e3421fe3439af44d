"""Offscreen rendering works from a plain Python process, and short episodes still get a strip."""
import os
import subprocess
import sys

from torchrl.envs.utils import RandomPolicy

from eama.envs import make_env
from eama.evaluation.play import render_episode


def test_mujoco_gl_defaults_to_egl_before_mujoco_is_imported():
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    code = ("from eama.envs import make_env; from eama.envs.render import ArenaRenderer; "
            "r = ArenaRenderer(make_env('1a1b'), width=64, height=48); print(r.render(0).shape)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "(48, 64, 3)"


def test_short_episode_video_and_strip(tmp_path):
    overrides = {"arena__episode_steps": 8}
    policy = RandomPolicy(make_env("2a1b", **overrides).full_action_spec)
    paths = render_episode("2a1b", policy, str(tmp_path), seed=0, env_overrides=overrides, every=4)
    assert paths is not None, "rendering failed"
    assert os.path.getsize(paths["video"]) > 0 and os.path.getsize(paths["strip"]) > 0
