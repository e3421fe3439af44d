"""Which settings make the authors' joints hold their limits, and what each costs.

    python experiments/scripts/limit_study.py [--envs 64] [--steps 500] [--quick] [--json PATH]

Each row is one arena setting (a revision of a profile plus make_env overrides, and for two probe-only
rows a change of the compiled model: limit impedance, limit margin); each is played by uniform random
actions and by trained 3 vs 2 policies (the revision-1 campaign's seed-0 MAT vs MAT and MLP vs MLP, and
the paper profile's MAT run, all trained in revision 1; their weights left the tree and git history keeps
them: RESTORE below brings them back), and measured
with eama.envs.limits.limit_excess: degrees past the limit, the share of agent-steps past 5% / 10% of a
joint's half-range, the speed at which joints hit their
limits, the deepest contact penetration, physics resets and env-steps/s (all settings in one process,
one after the other, so the speeds compare). Results: docs/environment.md, the limits row.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import mujoco
import torch

from eama.envs import make_env
from eama.envs.limits import limit_excess
from eama.evaluation.play import load_team_actor
from eama.storage.checkpoint import load_checkpoint

ROOT = Path(__file__).resolve().parents[2]
TRAINED = {"MAT": ROOT / "experiments/laptop-r1/runs/3a2b/mat-cur_vs_mat-cur-s0/checkpoints/last.pt",
           "MLP": ROOT / "experiments/laptop-r1/runs/3a2b/mlp-cur_vs_mlp-cur-s0/checkpoints/last.pt"}
PAPER_TRAINED = {"MAT": ROOT / "experiments/laptop-3a2b-paper/mat-cur_vs_mat-cur-s0/checkpoints/last.pt"}
# Their weights left the tree (docs/results.md); from the repository root this brings them back (untracked).
RESTORE = "git restore --source=5656222 -- " + " ".join(str(p.relative_to(ROOT)) for p in (*TRAINED.values(),
                                                                                           *PAPER_TRAINED.values()))


def rate(dt: float, n: int) -> dict:
    return {"physics__timestep": dt, "physics__substeps": n}


SAT = {"ant__target": "radians_saturated", "bug__target": "radians_saturated"}
PUBLIC = {"ant__target": "radians", "bug__target": "radians"}
STIFF = {"physics__joint_limits": "stiff"}
# (label, profile, revision, make_env overrides, model patch)
SETTINGS = [
    ("rev 1: public targets, soft limits (0.02 s), 1/240 x 4", "authors", 1, {}, None),
    ("public targets, stiff limits, 1/240 x 4", "authors", 2, {**PUBLIC, **rate(1 / 240, 4)}, None),
    ("public targets, stiff limits, 1/480 x 8", "authors", 2, {**PUBLIC, **rate(1 / 480, 8)}, None),
    ("public targets, stiff limits, 1/960 x 16", "authors", 2, {**PUBLIC, **rate(1 / 960, 16)}, None),
    ("saturated, soft limits (0.02 s), 1/240 x 4", "authors", 2, {"physics__joint_limits": "mujoco", **rate(1 / 240, 4)}, None),
    ("saturated, stiff limits, 1/120 x 2 (the public rate)", "authors", 2, rate(1 / 120, 2), None),
    ("saturated, stiff limits, 1/240 x 4", "authors", 2, rate(1 / 240, 4), None),
    ("saturated, stiff, impedance 0.99, 1/240 x 4", "authors", 2, rate(1 / 240, 4), {"solimp": (0.99, 0.999, 0.001)}),
    ("saturated, stiff, margin 0.02 rad, 1/240 x 4", "authors", 2, rate(1 / 240, 4), {"margin": 0.02}),
    ("saturated, stiff limits, 1/480 x 8", "authors", 2, rate(1 / 480, 8), None),
    ("rev 2: saturated, stiff limits, 1/600 x 10", "authors", 2, {}, None),
    ("paper rev 1: soft limits (0.02 s), 1/240 x 4", "paper", 1, {}, None),
    ("paper rev 2: stiff limits, 1/240 x 4", "paper", 2, {}, None),
]
QUICK = [0, 6, 10, 11, 12]  # --quick: the revisions and the stiff 1/240 row


def patch_model(env, patch: dict | None) -> None:
    """Probe-only changes of the compiled model (the rollout shares it, so they apply to every world)."""
    if not patch:
        return
    m = env.world.model
    hinge = m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
    if "solimp" in patch:
        m.jnt_solimp[hinge, :3] = patch["solimp"]
    if "margin" in patch:
        m.jnt_margin[hinge] = patch["margin"]


def trained_policy(path: Path):
    ck = load_checkpoint(path)
    actors = [load_team_actor(ck, t)[0] for t in ("ants", "bugs")]

    def act(td):
        with torch.no_grad():
            for a in actors:
                td = a(td)
        return td

    return act


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--quick", action="store_true", help="only the revisions and the stiff 1/240 row")
    parser.add_argument("--rows", default=None, help="only these rows of SETTINGS, by index (e.g. 0,6,10)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    rows = [SETTINGS[i] for i in QUICK] if args.quick else SETTINGS
    if args.rows:
        rows = [SETTINGS[int(i)] for i in args.rows.split(",")]
    print(f"3a2b, {args.envs} envs x {args.steps} steps per cell; {platform.machine()}, "
          f"{__import__('os').cpu_count()} cores, mujoco {mujoco.__version__}", flush=True)
    print("| setting | policy | ants past 5% / 10% | ants p99 / max [deg] | bugs past 5% / 10% | bugs p99 / max [deg] | "
          "max [% half-range] a / b | hit speed p50 a / b [rad/s] | penetration [mm] | resets | env-steps/s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    results = []
    missing = sorted({str(p.relative_to(ROOT)) for p in [*TRAINED.values(), *PAPER_TRAINED.values()] if not p.is_file()})
    if missing:
        print(f"limit_study: {missing} not in this tree: their rows are left out; to play them: {RESTORE}", file=sys.stderr)
    for label, profile, revision, over, patch in rows:
        policies = {"random": None, **{f"{k} (trained, rev 1)": v for k, v in
                                       (PAPER_TRAINED if profile == "paper" else TRAINED).items()}}
        for pname, path in policies.items():
            if path is not None and not path.is_file():
                continue
            env = make_env("3a2b", num_envs=args.envs, seed=0, profile=profile, revision=revision, **over)
            patch_model(env, patch)
            r = limit_excess(env, steps=args.steps, act=None if path is None else trained_policy(path))
            env.close()
            a, b = r["ants"], r["bugs"]
            print(f"| {label} | {pname} | {100 * a['past_5pct']:.2f}% / {100 * a['past_10pct']:.2f}% | "
                  f"{a['excess_deg_p99']:.2f} / {a['excess_deg_max']:.2f} | {100 * b['past_5pct']:.2f}% / "
                  f"{100 * b['past_10pct']:.2f}% | {b['excess_deg_p99']:.2f} / {b['excess_deg_max']:.2f} | "
                  f"{100 * a['excess_share_max']:.1f} / {100 * b['excess_share_max']:.1f} | "
                  f"{a['hit_speed_p50']:.1f} / {b['hit_speed_p50']:.1f} | {r['deepest_penetration_mm']:.0f} | "
                  f"{r['physics_resets']} | {r['env_steps_per_s']:.0f} |", flush=True)
            results.append({"setting": label, "profile": profile, "revision": revision, "overrides": over,
                            "patch": patch, "policy": pname, **r})
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    sys.exit(main())
