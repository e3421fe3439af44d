"""`python -m eama.bench contacts scenario=3a2b num_envs=16 steps=1000 policy=chase`: how much of MuJoCo
Warp's buffers the arena uses, to size them (eama.envs.warp_sim NCONMAX, NJMAX; docs/environment.md).

Steps the warp backend (on `device`, default the CPU) with a policy ("random": uniform actions;
"chase": the scripted gait at the nearest opponent, agents meeting and pushing; "zero": standing),
finished worlds respawned, and after every control step reads its last physics step's counts:
- contacts per world (d.contact.worldid), constraint rows per world (d.nefc): p50, p99, max;
- broadphase candidate pairs and contacts over all worlds (d.ncollision, d.nacon: MJWarp checks
  these totals against nworld x nconmax), divided by the number of worlds: max;
- control steps with an overflow bit set (physics resets).
The last line is one JSON object.
"""
from __future__ import annotations

import json

import numpy as np
import torch

from eama.utils.cli import parse_overrides, require

DEFAULTS = {"scenario": "3a2b", "num_envs": 16, "steps": 1000, "policy": "random", "seed": 0, "profile": "authors",
            "device": "cpu"}
POLICIES = ["random", "chase", "zero"]


def _policy(env, name: str):
    if name == "chase":
        from eama.envs.gaits import ChasePolicy

        return ChasePolicy(env)
    if name == "zero":
        def zero(td):
            for team, n in env.team_sizes.items():
                td[team, "action"] = torch.zeros(env.num_envs, n, env.act_dims[team], device=env.device)
            return td
        return zero
    return env.rand_action


def _quantiles(x: np.ndarray) -> dict:
    return {"p50": float(np.percentile(x, 50)), "p99": float(np.percentile(x, 99)), "max": int(x.max())}


def measure(scenario: str, num_envs: int, steps: int, policy: str, seed: int, profile: str, device: str) -> dict:
    from eama.envs import make_env

    env = make_env(scenario, num_envs=num_envs, seed=seed, profile=profile, device=device, physics__backend="warp")
    d, act = env.sim._d, _policy(env, policy)
    contacts, rows, pooled_pairs, pooled_contacts, overflowed = [], [], [], [], 0
    td = env.reset()
    for _ in range(steps):
        td = act(td)
        td, td = env.step_and_maybe_reset(td)
        nacon, ncol = int(d.nacon.numpy()[0]), int(d.ncollision.numpy()[0])
        worlds = d.contact.worldid.numpy()[:min(nacon, d.naconmax)]
        contacts.append(np.bincount(worlds, minlength=num_envs))
        rows.append(d.nefc.numpy().copy())
        pooled_pairs.append(ncol / num_envs)
        pooled_contacts.append(nacon / num_envs)
        overflowed += int(env.sim.overflow().any())
    env.close()
    return {"scenario": scenario, "profile": profile, "policy": policy, "num_envs": num_envs, "steps": steps,
            "contacts_per_world": _quantiles(np.concatenate(contacts)), "rows_per_world": _quantiles(np.concatenate(rows)),
            "pooled_pairs_per_world_max": round(max(pooled_pairs), 2),
            "pooled_contacts_per_world_max": round(max(pooled_contacts), 2),
            "overflow_steps": overflowed, "nconmax": d.naconmax // num_envs, "njmax": d.njmax,
            "physics_resets": env.physics_resets_total}


def main(overrides: list[str]) -> None:
    prog = "eama.bench contacts"
    args = parse_overrides(overrides, DEFAULTS, prog=prog)
    require(prog, args, minimum={"num_envs": 1, "steps": 1}, choices={"policy": POLICIES})
    from eama.envs import parse_scenario

    parse_scenario(args["scenario"])
    result = measure(args["scenario"], args["num_envs"], args["steps"], args["policy"], args["seed"], args["profile"],
                     args["device"])
    c, r = result["contacts_per_world"], result["rows_per_world"]
    print(f"{args['scenario']} x {args['num_envs']} worlds, {args['steps']} steps, policy {args['policy']}: contacts per "
          f"world p50 {c['p50']:.0f} p99 {c['p99']:.0f} max {c['max']}; rows p50 {r['p50']:.0f} p99 {r['p99']:.0f} "
          f"max {r['max']}; pooled per world: pairs <= {result['pooled_pairs_per_world_max']}, contacts <= "
          f"{result['pooled_contacts_per_world_max']}; overflow steps {result['overflow_steps']} "
          f"(nconmax {result['nconmax']}, njmax {result['njmax']})")
    print(json.dumps(result))
