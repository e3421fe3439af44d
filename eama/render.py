"""`python -m eama.render`: render one episode of the arena to a video and a snapshot strip (Figure 7 style).

    MUJOCO_GL=egl python -m eama.render scenario=3a2b [policy=scripted|random|zero] [steps=1000]
        [seed=0] [profile=authors|paper] [out=outputs/render/<scenario>_<policy>_<profile>_s<seed>] [fps=15] [every=4] [width=480]
        [height=360] [frames=6] [format=mp4|gif] [elevation=-60]

The command line over eama.envs.render (the renderer, the episode recording and the writers), kept
out of the env package so that it imports nothing above itself.
"""
from __future__ import annotations

import sys
from pathlib import Path

import torch

from eama.envs.render import POLICIES, make_policy, render_episode, write_outputs
from eama.utils.cli import parse_overrides, signature_defaults

_ARGS = {"scenario": str, "steps": int, "policy": str, "seed": int, "out": str, "fps": int, "every": int,
         "width": int, "height": int, "frames": int, "format": str, "elevation": float, "profile": str}
# The command's own options, then the library's defaults of the image and video options (one place each)
_IMAGE = signature_defaults(render_episode)
_VIDEO = signature_defaults(write_outputs, {"strip_frames": "frames", "video_format": "format"})
_DEFAULTS = {"scenario": "3a2b", "steps": None, "policy": "scripted", "seed": 0, "out": None,
             "fps": _VIDEO["fps"], "every": 4, "width": _IMAGE["width"], "height": _IMAGE["height"],
             "frames": _VIDEO["frames"], "format": _VIDEO["format"], "elevation": _IMAGE["elevation"], "profile": "authors"}


HELP = {"scenario": "2a1b, 3a2b, ... (<m>a<n>b)", "steps": "episode steps (empty: the whole episode)",
        "policy": f"who acts: {' | '.join(POLICIES)}", "seed": "the episode's seed", "profile": "authors | paper",
        "out": "output stem (empty: outputs/render/<scenario>_<policy>_<profile>_s<seed>)", "fps": "video frames a second",
        "every": "render every k-th step", "width": "frame width (px)", "height": "frame height (px)",
        "frames": "snapshots in the strip", "format": "mp4 | gif", "elevation": "camera elevation (degrees)"}


def parse_args(argv: list[str]) -> dict:
    args = parse_overrides(argv, _DEFAULTS, types=_ARGS, prog="eama.render", helps=HELP, doc=__doc__.split("\n\n")[0])
    if args["policy"] not in POLICIES:
        raise SystemExit(f"eama.render: unknown policy {args['policy']!r}; expected one of {', '.join(POLICIES)}")
    for key, lo in (("fps", 1), ("every", 1), ("frames", 1), ("width", 16), ("height", 16)):
        if args[key] < lo:
            raise SystemExit(f"eama.render: {key}={args[key]} must be >= {lo}")
    if args["steps"] is not None and args["steps"] < 1:
        raise SystemExit(f"eama.render: steps={args['steps']} must be >= 1 (or left out: the whole episode)")
    if args["format"] not in ("mp4", "gif"):
        raise SystemExit(f"eama.render: format={args['format']!r} unknown; expected mp4 or gif")
    if args["out"] is None:  # one folder per episode: another seed or profile never overwrites it
        args["out"] = f"outputs/render/{args['scenario']}_{args['policy']}_{args['profile']}_s{args['seed']}"
    return args


def main(argv: list[str] | None = None) -> dict[str, Path]:
    from eama.envs import make_env

    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        env = make_env(args["scenario"], num_envs=1, seed=args["seed"], profile=args["profile"])
    except ValueError as err:
        raise SystemExit(f"eama.render: {err}") from None
    torch.manual_seed(args["seed"])
    try:
        policy = make_policy(args["policy"], env, seed=args["seed"])
        ep = render_episode(env, policy, steps=args["steps"], every=args["every"], width=args["width"],
                            height=args["height"], elevation=args["elevation"])
        panels = min(args["frames"], len(ep.frames))  # a short episode: as many panels as it has frames
        if panels < args["frames"]:
            print(f"render: the episode has {len(ep.frames)} rendered frames: a strip of {panels}, not "
                  f"{args['frames']}", file=sys.stderr)
        paths = write_outputs(ep, args["out"], fps=args["fps"], strip_frames=panels, video_format=args["format"])
    except ValueError as err:
        raise SystemExit(f"eama.render: {err}") from None
    names = {1: "ants win", 2: "bugs win", 3: "draw"}
    print(f"{args['scenario']} policy={args['policy']} seed={args['seed']}: {len(ep.frames)} frames, "
          f"last step {ep.timesteps[-1]}, outcome: {names.get(ep.outcome, 'running')}")
    for kind, p in paths.items():
        print(f"{kind}: {p}")
    env.close()
    return paths


if __name__ == "__main__":
    main()
