"""Render one arena episode offscreen: a video and a strip of snapshots like the paper's Figure 7.

    MUJOCO_GL=egl python -m eama.render scenario=3a2b [policy=scripted|random|zero] [steps=1000]
        [seed=0] [out=outputs/render/3a2b_scripted] [fps=15] [every=4] [width=480] [height=360]
        [frames=6] [format=mp4|gif]

Writes `<out>.mp4` (or .gif) and `<out>_strip.png`. The ring is drawn at the current radius (its
colour goes from white at R0 to red near 0), every agent has its own colour (legend: Ant 0/1/..,
Bug 0/1/..), and each strip panel is labelled with its timestep. The camera is fixed on the ring,
so eliminated agents (parked 40 m out by the env) leave the picture.

From code (e.g. an evaluation with a trained policy `td -> td`):

    env = make_env("3a2b", num_envs=1, seed=0)
    ep = render_episode(env, policy, every=4)
    write_outputs(ep, "outputs/render/ep0", fps=15, strip_frames=6)
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np
import torch

from eama.envs.episodes import play

# Warm colours for ants, cool for bugs: each agent distinct, each team recognisable.
ANT_COLORS = ((0.89, 0.10, 0.11), (1.00, 0.50, 0.00), (0.95, 0.85, 0.15), (0.65, 0.34, 0.16), (0.97, 0.51, 0.75))
BUG_COLORS = ((0.22, 0.49, 0.72), (0.60, 0.31, 0.64), (0.10, 0.70, 0.70), (0.20, 0.25, 0.55), (0.40, 0.40, 0.40))
RING_START = np.array([0.95, 0.95, 0.95])  # ring colour at the initial radius (white) ...
RING_END = np.array([0.85, 0.05, 0.05])  # ... reddening as the radius goes to 0
RING_SEGMENTS = 96
RING_WIDTH = 0.05  # capsule radius of the ring segments [m]
POLICIES = ("scripted", "random", "zero")
Policy = Callable  # td -> td, writes (team, "action")


def agent_colors(env) -> dict[str, tuple[float, float, float]]:
    """Agent name ("Ant0", "Bug1", ...) -> RGB in [0, 1]."""
    out = {}
    for a in env.world.agents:
        palette = ANT_COLORS if a.team == "ants" else BUG_COLORS
        out[a.name] = palette[a.index % len(palette)]
    return out


def ring_color(radius: float, radius0: float) -> np.ndarray:
    frac = float(np.clip(radius / radius0, 0.0, 1.0))
    return RING_END + (RING_START - RING_END) * frac


@dataclass
class Episode:
    frames: list[np.ndarray]  # [H, W, 3] uint8
    timesteps: list[int]  # control step of each frame
    radii: list[float]  # ring radius of each frame
    names: list[str]  # agent names, global order
    colors: dict[str, tuple[float, float, float]]
    outcome: int = 0  # eama.envs.OUTCOME_* of the episode (0: still running when stopped)
    info: dict = field(default_factory=dict)


class ArenaRenderer:
    """Offscreen renderer of one env of a `SumoEnv` batch, on a recoloured copy of its model."""

    def __init__(self, env, width: int = 480, height: int = 360, elevation: float = -60.0, azimuth: float = 90.0,
                 distance: float | None = None) -> None:
        for label, value in (("width", width), ("height", height)):
            if not isinstance(value, int) or value < 16:
                raise ValueError(f"{label} must be an integer >= 16 pixels, got {value!r}")
        self.env = env
        self.model = copy.deepcopy(env.world.model)  # recolour a copy: the simulated model stays untouched
        # The offscreen buffer must hold the frame (the default is 640x480).
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, height)
        self.colors = agent_colors(env)
        prefixes = {("ant" if a.team == "ants" else "bug") + f"{a.index}/": a.name for a in env.world.agents}
        for g in range(self.model.ngeom):
            body = self.model.body(self.model.geom_bodyid[g]).name
            for prefix, name in prefixes.items():
                if body.startswith(prefix):
                    self.model.geom_rgba[g] = (*self.colors[name], 1.0)
                    self.model.geom_matid[g] = -1
        self.data = mujoco.MjData(self.model)
        self.width, self.height = width, height
        self.renderer = mujoco.Renderer(self.model, height=height, width=width)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.lookat[:] = (0.0, 0.0, 0.0)
        self.camera.elevation = elevation
        self.camera.azimuth = azimuth
        r0 = env.cfg.arena.radius
        # Fit the whole initial ring (plus a leg's length) in the smaller field of view.
        fovy = math.radians(self.model.vis.global_.fovy)
        half = min(fovy, 2 * math.atan(math.tan(fovy / 2) * width / height)) / 2
        self.camera.distance = distance if distance is not None else (r0 + 0.7) / math.tan(half)
        self.radius0 = r0

    def render(self, env_index: int = 0) -> np.ndarray:
        """Current state of env `env_index` with the ring at its current radius: [H, W, 3] uint8."""
        return self.render_state(self.env.sim.state_t[env_index].cpu(), int(self.env.step_count[env_index]))

    def render_state(self, state, step: int) -> np.ndarray:
        """A recorded full-physics state (as in `env.sim.state_t[b]`) at control step `step`."""
        state = np.asarray(state, dtype=np.float64)
        mujoco.mj_setState(self.model, self.data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(self.model, self.data)
        radius = float(self.env.radius(torch.tensor([step]))[0])
        self.renderer.update_scene(self.data, camera=self.camera)
        self.add_ring(radius)
        return self.renderer.render().copy()

    def add_ring(self, radius: float) -> None:
        scene = self.renderer.scene
        if radius <= 0:
            return
        rgba = np.append(ring_color(radius, self.radius0), 1.0).astype(np.float32)
        angles = np.linspace(0, 2 * np.pi, RING_SEGMENTS + 1)
        pts = np.stack([radius * np.cos(angles), radius * np.sin(angles), np.full_like(angles, 0.01)], 1)
        for i in range(RING_SEGMENTS):
            if scene.ngeom >= scene.maxgeom:
                break
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, RING_WIDTH, pts[i], pts[i + 1])
            scene.ngeom += 1

    def close(self) -> None:
        self.renderer.close()


def make_policy(name: str, env, seed: int = 0) -> Policy:
    """Stand-in policies until trained ones exist: scripted (ChasePolicy), random, zero."""
    if name == "scripted":
        from eama.envs.gaits import ChasePolicy

        return ChasePolicy(env)
    if name == "random":
        gen = torch.Generator().manual_seed(seed)

        def random_policy(td):
            for team in ("ants", "bugs"):
                shape = env.action_spec[team, "action"].shape
                td[team, "action"] = (torch.rand(shape, generator=gen) * 2 - 1).to(env.device)
            return td

        return random_policy
    if name == "zero":
        def zero_policy(td):
            for team in ("ants", "bugs"):
                td[team, "action"] = torch.zeros(env.action_spec[team, "action"].shape, device=env.device)
            return td

        return zero_policy
    raise ValueError(f"unknown policy {name!r}; expected one of {POLICIES} (or pass a callable td -> td)")


def render_episode(env, policy: Policy, steps: int | None = None, every: int = 1, env_index: int = 0,
                   width: int = 480, height: int = 360, elevation: float = -60.0, progress: bool = True,
                   renderer: ArenaRenderer | None = None) -> Episode:
    """Reset `env`, run `policy` (td -> td with the actions) for up to `steps` control steps (default:
    the episode length) or until env `env_index` is done, rendering every `every` steps (and the
    first and last state)."""
    if steps is None:
        steps = env.cfg.arena.episode_steps
    if not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    if not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be an integer >= 1, got {every!r}")
    if not 0 <= env_index < env.num_envs:
        raise ValueError(f"env_index {env_index} out of range for an env with num_envs={env.num_envs}")
    if not callable(policy):
        raise TypeError(f"policy must be a callable td -> td, got {type(policy).__name__}")
    own = renderer is None
    renderer = renderer or ArenaRenderer(env, width=width, height=height, elevation=elevation)
    ep = Episode(frames=[], timesteps=[], radii=[], names=[a.name for a in env.world.agents], colors=renderer.colors)

    def grab(*_) -> None:
        t = int(env.step_count[env_index])
        ep.frames.append(renderer.render(env_index))
        ep.timesteps.append(t)
        ep.radii.append(float(env.radius(env.step_count[env_index:env_index + 1])[0]))

    def on_step(td, k: int) -> bool:
        done = bool(td["next", "done"][env_index])
        if k % every == 0 or done or k == steps:
            grab()
        if done:
            ep.outcome = int(td["next", "outcome"][env_index])
        return done

    # the arena's one episode loop, without resets: the frames are those of env_index's first episode
    play(env, policy, max_steps=steps, reset=False, on_reset=grab, on_step=on_step,
         progress="render" if progress else None)
    if own:
        renderer.close()
    return ep


def _label(frame: np.ndarray, text: str) -> np.ndarray:
    """Write `text` in the top-left corner of a frame (for the video)."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    draw.rectangle([0, 0, 8 + 7 * len(text), 16], fill=(0, 0, 0))
    draw.text((4, 3), text, fill=(255, 255, 255))
    return np.asarray(img)


def strip_indices(n_frames: int, panels: int) -> list[int]:
    """`panels` frame indices spread uniformly over the episode, first and last included."""
    if not isinstance(panels, int) or panels < 1:
        raise ValueError(f"frames (strip panels) must be an integer >= 1, got {panels!r}")
    if panels > n_frames:
        raise ValueError(f"asked for {panels} strip panels but the episode has only {n_frames} rendered frames; "
                         f"lower frames= or render more often (every=)")
    return np.linspace(0, n_frames - 1, panels).round().astype(int).tolist()


def write_strip(ep: Episode, path: str | Path, panels: int = 6, dpi: int = 100,
                series: dict[str, tuple[list, list]] | None = None) -> Path:
    """Figure-7-style strip: `panels` snapshots in a row, each titled with its timestep, legend below.

    `series` (optional): {name: (timesteps, values)} curves drawn one per row under the snapshots on
    a shared time axis, with the snapshot times marked (e.g. eama.evaluation.formation's per-step metrics).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    idx = strip_indices(len(ep.frames), panels)
    h, w = ep.frames[0].shape[:2]
    panel_w = 2.6  # inches per panel
    series = {k: v for k, v in (series or {}).items() if np.isfinite(np.asarray(v[1], dtype=float)).any()}
    row_h = 0.75  # inches per series row
    img_h = panel_w * h / w + 0.75
    fig = plt.figure(figsize=(panel_w * panels, img_h + row_h * len(series) + (0.3 if series else 0)), dpi=dpi)
    grid = fig.add_gridspec(1 + len(series), panels, height_ratios=[img_h] + [row_h] * len(series))
    axes = np.array([[fig.add_subplot(grid[0, j]) for j in range(panels)]])
    for r, (name, (ts, vs)) in enumerate(series.items(), start=1):
        ax = fig.add_subplot(grid[r, :])
        ax.plot(ts, vs, lw=1, color="0.2")
        for i in idx:
            ax.axvline(ep.timesteps[i], color="0.7", lw=0.6, ls=":")
        ax.set_xlim(ep.timesteps[0], max(ep.timesteps[-1], ep.timesteps[0] + 1))
        ax.set_ylabel(name, rotation=0, ha="right", va="center", fontsize=7)
        ax.tick_params(labelsize=6)
        if r < len(series):
            ax.set_xticklabels([])
        else:
            ax.set_xlabel("control step", fontsize=7)
    for ax, i in zip(axes[0], idx):
        ax.imshow(ep.frames[i])
        ax.set_title(f"t = {ep.timesteps[i]}   R = {ep.radii[i]:.2f}", fontsize=8, pad=2)
        ax.set_xticks([])
        ax.set_yticks([])
    handles = [Patch(color=ep.colors[n], label=n.replace("Ant", "Ant ").replace("Bug", "Bug ")) for n in ep.names]
    if series:
        fig.legend(handles=handles, loc="upper center", ncol=len(handles), fontsize=8, frameon=False)
        fig.subplots_adjust(left=0.08, right=0.995, top=1 - 0.3 / fig.get_figheight(),
                            bottom=0.35 / fig.get_figheight(), wspace=0.03, hspace=0.25)
    else:
        fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
        fig.subplots_adjust(left=0.005, right=0.995, top=0.9, bottom=0.16, wspace=0.03)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def write_outputs(ep: Episode, out: str | Path, fps: int = 15, strip_frames: int = 6, video_format: str = "mp4",
                  video: bool = True, series: dict[str, tuple[list, list]] | None = None) -> dict[str, Path]:
    """Write `<out>.mp4|.gif` (timestep and radius on every frame) and `<out>_strip.png` (with optional
    metric `series` under the snapshots, see `write_strip`)."""
    import imageio.v2 as imageio

    if video_format not in ("mp4", "gif"):
        raise ValueError(f"unknown video format {video_format!r}; expected 'mp4' or 'gif'")
    if not isinstance(fps, int) or fps < 1:
        raise ValueError(f"fps must be an integer >= 1, got {fps!r}")
    if not ep.frames:
        raise ValueError("the episode has no frames to write")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    paths = {"strip": write_strip(ep, out.with_name(out.name + "_strip.png"), strip_frames, series=series)}
    if video:
        frames = [_label(f, f"t={t} R={r:.2f}") for f, t, r in zip(ep.frames, ep.timesteps, ep.radii)]
        vpath = out.with_name(out.name + "." + video_format)
        if video_format == "mp4":
            # 16-pixel macro blocks: let ffmpeg pad rather than resize, so pixels stay exact.
            imageio.mimwrite(vpath, frames, fps=fps, macro_block_size=1, codec="libx264", quality=6)
        else:
            imageio.mimwrite(vpath, frames, duration=1000 / fps, loop=0)
        paths["video"] = vpath
    return paths
