"""`python -m eama.bench gpu device=cuda sizes=[1024,4096,16384] out=PATH`: the GPU check of physics.backend=warp,
in one process so that MJWarp's kernels are compiled once (experiments/gpu/check.sh runs it on a lent machine).

1. correctness: `parity_worlds` worlds stepped by C MuJoCo (on the CPU) and by MJWarp on `device` from the same
   spawn (joints moved 0.02 rad inside their limits, where round-off cannot switch a limit), `parity_steps`
   control steps of the same random actions: the largest |qpos difference| after each step (bound
   PARITY_TOL, the CPU tests' bound, tests/test_env_warp.py) and whether the done flags agree;
2. env throughput at each of `sizes` worlds (eama.bench.env.measure: env-steps/s through the EnvBase, the
   captured graph alone, physics steps/s, the device's used memory);
3. a short training (`python -m eama.bench train` in a child process, `train_envs` worlds x `train_horizon`
   steps, `train_epochs` timed epochs): env and train frames/s, memory.
Each part's time is kept. The last line is one JSON object, also written to `out` when given.
"""
from __future__ import annotations

import gc
import json
import subprocess
import sys
import time

import torch

from eama.utils.cli import parse_overrides, require, require_device

DEFAULTS = {"device": "cuda", "scenario": "3a2b", "sizes": [1024, 4096, 16384], "steps": 20, "parity_worlds": 4,
            "parity_steps": 5, "train_envs": 4096, "train_horizon": 16, "train_epochs": 2, "arch": "mat",
            "minibatch_size": 4096, "out": ""}
PARITY_TOL = 1e-5


def parity(scenario: str, device: str, num_envs: int, steps: int, seed: int = 3) -> dict:
    """C on the CPU against warp on `device`, same spawn and actions: max |dqpos| per control step."""
    from eama.envs import make_env

    c = make_env(scenario, num_envs=num_envs, seed=seed)
    w = make_env(scenario, num_envs=num_envs, seed=seed, physics__backend="warp", device=device)
    c.reset(), w.reset()
    jq = c.obs_builder.joint_qpos
    inside = torch.clamp(c.sim.state_t[:, jq], c._joint_lo + 0.02, c._joint_hi - 0.02)
    c.sim.state_t[:, jq] = inside
    w.sim.state_t[:, jq] = inside.to(w.device)
    qo, nq = c.world.qpos_offset, c.world.model.nq
    g = torch.Generator().manual_seed(0)
    dq, done_equal = [], True
    for _ in range(steps):
        td = c.action_spec.zero()
        for team in ("ants", "bugs"):
            td[team, "action"] = torch.rand(td[team, "action"].shape, generator=g) * 2 - 1
        nc, nw = c.step(td.clone())["next"], w.step(td.clone().to(w.device))["next"]
        dq.append(float((w.sim.state_t[:, qo:qo + nq].cpu() - c.sim.state_t[:, qo:qo + nq]).abs().max()))
        done_equal &= bool(torch.equal(nw["done"].cpu(), nc["done"]))
    return {"worlds": num_envs, "control_steps": steps, "max_abs_dqpos": dq, "bound": PARITY_TOL,
            "within_bound": max(dq) < PARITY_TOL, "done_equal": done_equal, "warp_device": str(w.device)}


def _train(args: dict) -> dict:
    cmd = [sys.executable, "-m", "eama.bench", "train", f"scenario={args['scenario']}", f"arch={args['arch']}",
           f"num_envs={args['train_envs']}", f"horizon={args['train_horizon']}", f"epochs={args['train_epochs']}",
           f"minibatch_size={min(args['minibatch_size'], args['train_envs'] * args['train_horizon'])}",
           f"device={args['device']}", "physics.backend=warp"]
    child = subprocess.run(cmd, capture_output=True, text=True)
    if child.returncode != 0:
        return {"error": (child.stderr.strip().splitlines() or ["no output"])[-1], "command": " ".join(cmd[1:])}
    return json.loads(child.stdout.strip().splitlines()[-1])


def main(overrides: list[str]) -> None:
    from eama.bench.env import _machine, measure

    prog = "eama.bench gpu"
    args = parse_overrides(overrides, DEFAULTS, prog=prog)
    require(prog, args, minimum={"steps": 5, "parity_worlds": 1, "parity_steps": 1, "train_envs": 1,
                                 "train_horizon": 1, "train_epochs": 1, "minibatch_size": 1})
    require_device(prog, args["device"])
    if not args["sizes"] or min(args["sizes"]) < 1:
        raise SystemExit(f"{prog}: sizes={args['sizes']!r} must list world counts >= 1, e.g. sizes=[1024,4096]")
    report = {"machine": _machine(), "device": args["device"],
              "gpu": torch.cuda.get_device_name(torch.device(args["device"])) if args["device"].startswith("cuda") else None}
    t0 = time.perf_counter()
    report["parity"] = parity(args["scenario"], args["device"], args["parity_worlds"], args["parity_steps"])
    report["parity"]["seconds"] = round(time.perf_counter() - t0, 1)  # MJWarp's first compilation included
    print(f"parity: max |dqpos| per step {report['parity']['max_abs_dqpos']} (bound {PARITY_TOL}), "
          f"done flags equal: {report['parity']['done_equal']}", flush=True)
    report["env"] = []
    for n in args["sizes"]:
        gc.collect()  # the last size's worlds freed before the next is built (its memory is read after)
        if args["device"].startswith("cuda"):
            torch.cuda.empty_cache()  # and torch's cache of their blocks handed back, or the next size's reading holds them
        t0 = time.perf_counter()
        row = measure(args["scenario"], n, args["steps"], warmup=3, seed=0, nthread=2, backend="warp",
                      device=args["device"])
        row["seconds"] = round(time.perf_counter() - t0, 1)
        report["env"].append(row)
        print(f"env {n} worlds: {row['env_steps_per_s']:.0f} env-steps/s ({row['physics_steps_per_s']:.0f} physics "
              f"steps/s in the graph alone), device memory used {row['gpu_used_mb']} MB", flush=True)
    t0 = time.perf_counter()
    report["train"] = _train(args)
    report["train"]["seconds"] = round(time.perf_counter() - t0, 1)
    print(f"train: {report['train'].get('train_frames_per_s')} frames/s "
          f"(env alone {report['train'].get('env_frames_per_s')})", flush=True)
    line = json.dumps(report)
    if args["out"]:
        with open(args["out"], "w") as f:
            f.write(line + "\n")
    print(line)
