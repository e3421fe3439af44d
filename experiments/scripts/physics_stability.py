"""Compare physics settings under long random rollouts: divergences, penetration, speed.

    python experiments/scripts/physics_stability.py [num_envs] [steps] [profile] [key=value,...]

For each (timestep, substeps, integrator) at 60 Hz control (or 30 Hz for the coarse one), runs
3a2b of an arena profile (default: both, "authors" then "paper") with uniform random actions and
reports physics resets, the deepest contact penetration seen on sampled states, the highest
torso, and env-steps/s. Results: docs/environment.md.
"""
from __future__ import annotations

import sys
import time

import mujoco
import torch
from tqdm import tqdm

from eama.envs import make_env
from eama.envs.limits import deepest_penetration

SETTINGS = [  # (timestep, substeps, integrator)
    (1 / 240, 4, "implicitfast"),
    (1 / 240, 4, "euler"),
    (1 / 120, 2, "implicitfast"),
    (1 / 60, 1, "implicitfast"),
]
if len(sys.argv) > 5:  # a subset of SETTINGS by index, e.g. 0,2
    SETTINGS = [SETTINGS[int(i)] for i in sys.argv[5].split(",")]


def run(profile, timestep, substeps, integrator, num_envs, steps, extra=None):
    env = make_env("3a2b", num_envs=num_envs, seed=0, profile=profile, physics__timestep=timestep,
                   physics__substeps=substeps, physics__integrator=integrator, **(extra or {}))
    td = env.reset()
    g = torch.Generator().manual_seed(0)
    data = mujoco.MjData(env.world.model)
    deepest, highest = 0.0, 0.0
    start = time.perf_counter()
    torque = 0.0
    for t in tqdm(range(steps), desc=f"{profile} dt={timestep:.4f} x{substeps} {integrator}", leave=False):
        for team in ("ants", "bugs"):
            td[team, "action"] = torch.rand(env.action_spec[team, "action"].shape, generator=g) * 2 - 1
        td, _ = env.step_and_maybe_reset(td)  # finished worlds respawn, as in training
        td = env.step_mdp(td)
        torque = max(torque, float(env.sim.sensordata_t.abs().max()))
        highest = max(highest, float(td["ants", "observation"][..., 2].max()), float(td["bugs", "observation"][..., 2].max()))
        if t % 50 == 0:  # penetration on a sample of worlds
            deepest = max(deepest, deepest_penetration(env, data))
    rate = steps * num_envs / (time.perf_counter() - start)
    return env.physics_resets_total, deepest, highest, torque, rate


def main() -> None:
    num_envs = int(sys.argv[1]) if len(sys.argv) > 1 else 64
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 1000
    profiles = [sys.argv[3]] if len(sys.argv) > 3 else ["authors", "paper"]
    # extra make_env overrides, e.g. ant__max_torque=15,bug__max_torque=15 (numbers only)
    extra = {k: float(v) for k, v in (kv.split("=") for kv in sys.argv[4].split(","))} if len(sys.argv) > 4 else {}
    torch.set_num_threads(1)
    print(f"3a2b, {num_envs} envs x {steps} steps, uniform random actions, overrides {extra or 'none'}")
    print("| profile | timestep | substeps | integrator | control Hz | physics resets | deepest penetration [mm] | "
          "highest torso [m] | peak actuator torque [N m] | env-steps/s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for profile in profiles:
        for timestep, substeps, integrator in SETTINGS:
            resets, deepest, highest, torque, rate = run(profile, timestep, substeps, integrator, num_envs, steps, extra)
            print(f"| {profile} | 1/{round(1 / timestep)} | {substeps} | {integrator} | {round(1 / (timestep * substeps))} | "
                  f"{resets} | {deepest * 1000:.1f} | {highest:.2f} | {torque:.0f} | {rate:.0f} |", flush=True)


if __name__ == "__main__":
    main()
