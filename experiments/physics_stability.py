"""Compare physics settings under long random rollouts: divergences, penetration, speed.

    python experiments/physics_stability.py [num_envs] [steps]

For each (timestep, substeps, integrator) at 60 Hz control (or 30 Hz for the coarse one), runs
3a2b with uniform random actions and reports physics resets, the deepest contact penetration
seen on sampled states, the highest torso, and env-steps/s. Results: docs/environment.md.
"""
from __future__ import annotations

import sys
import time

import mujoco
import numpy as np
import torch
from tqdm import tqdm

from eama.envs import make_env

SETTINGS = [  # (timestep, substeps, integrator)
    (1 / 240, 4, "implicitfast"),
    (1 / 240, 4, "euler"),
    (1 / 120, 2, "implicitfast"),
    (1 / 60, 1, "implicitfast"),
]


def run(timestep, substeps, integrator, num_envs, steps):
    env = make_env("3a2b", num_envs=num_envs, seed=0, physics__timestep=timestep, physics__substeps=substeps,
                   physics__integrator=integrator)
    td = env.reset()
    g = torch.Generator().manual_seed(0)
    data = mujoco.MjData(env.world.model)
    deepest, highest = 0.0, 0.0
    start = time.perf_counter()
    for t in tqdm(range(steps), desc=f"dt={timestep:.4f} x{substeps} {integrator}", leave=False):
        for team in ("ants", "bugs"):
            td[team, "action"] = torch.rand(env.action_spec[team, "action"].shape, generator=g) * 2 - 1
        td = env.step_mdp(env.step(td))
        highest = max(highest, float(td["ants", "observation"][..., 2].max()), float(td["bugs", "observation"][..., 2].max()))
        if t % 50 == 0:  # penetration on a sample of worlds
            for b in range(0, num_envs, max(1, num_envs // 8)):
                mujoco.mj_setState(env.world.model, data, env.sim.state[b], mujoco.mjtState.mjSTATE_FULLPHYSICS)
                mujoco.mj_forward(env.world.model, data)
                if data.ncon:
                    deepest = max(deepest, float(-np.min(data.contact.dist[: data.ncon])))
    rate = steps * num_envs / (time.perf_counter() - start)
    return env.physics_resets_total, deepest, highest, rate


def main() -> None:
    num_envs = int(sys.argv[1]) if len(sys.argv) > 1 else 64
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 1000
    torch.set_num_threads(1)
    print(f"3a2b, {num_envs} envs x {steps} steps, uniform random actions")
    print("| timestep | substeps | integrator | control Hz | physics resets | deepest penetration [mm] | highest torso [m] | env-steps/s |")
    print("|---|---|---|---|---|---|---|---|")
    for timestep, substeps, integrator in SETTINGS:
        resets, deepest, highest, rate = run(timestep, substeps, integrator, num_envs, steps)
        print(f"| 1/{round(1 / timestep)} | {substeps} | {integrator} | {round(1 / (timestep * substeps))} | {resets} | "
              f"{deepest * 1000:.1f} | {highest:.2f} | {rate:.0f} |")


if __name__ == "__main__":
    main()
