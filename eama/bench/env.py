"""`python -m eama.bench env scenario=3a2b num_envs=1024 [profile=authors|paper] [revision=N] [baseline=true] [scaling=false]
[physics.backend=c|warp] [device=cpu|cuda]`

Measures
- env_steps_per_s: `SumoEnv.step` with TensorDicts in and out (fixed random actions),
- raw_steps_per_s: the same worlds stepped by the bare C rollout (same substeps and threads,
  state fed back, nothing else),
- ratio = env / raw (how much the Python side costs),
- baseline_steps_per_s: a TorchRL `ParallelEnv` of single-env instances (2 workers), the
  pattern a user would otherwise write, and speedup = env / baseline,
- with scaling=true, a table over num_envs (64..1024) and agent counts, each in a fresh
  process so that its peak memory (max RSS) is its own.
- physics.backend=warp (MuJoCo Warp on `device`): the same, and on the CPU device the C backend's
  env_steps_per_s measured in the same run beside it (c_env_steps_per_s, warp_over_c); on a GPU its
  memory (gpu_used_mb: the device's used memory after the run; the ParallelEnv baseline is skipped).
The last printed line is one JSON object.
"""
from __future__ import annotations

import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time

import torch

from eama.utils.cli import parse_overrides, require, require_device

DEFAULTS = {"scenario": "3a2b", "num_envs": 1024, "steps": 40, "warmup": 5, "seed": 0, "nthread": 2,
            "baseline": True, "baseline_workers": 2, "baseline_steps": 200, "scaling": False,
            "single": False, "profile": "authors", "revision": 0,  # revision 0: the profile's latest
            "physics.backend": "c", "device": "cpu"}


def _machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, {platform.python_version()}"


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _sync(env) -> None:
    if env.device.type == "cuda":  # a device runs behind the host: time what it did, not what was queued
        torch.cuda.synchronize(env.device)


def _gpu_used_mb(device: str) -> float | None:
    if not device.startswith("cuda"):
        return None
    free, total = torch.cuda.mem_get_info(torch.device(device))
    return round((total - free) / 2**20, 1)


def _timed(env, td, n: int, raw: bool) -> float:
    """env-steps/s over `n` steps: env.step with TensorDicts, or (raw) the bare simulator (the C rollout or
    the captured MJWarp graph), nothing else."""
    start = time.perf_counter()
    for _ in range(n):
        env.sim.step() if raw else env.step(td)
    _sync(env)
    return n * env.num_envs / (time.perf_counter() - start)


def measure(scenario: str, num_envs: int, steps: int, warmup: int, seed: int, nthread: int, rounds: int = 5,
            profile: str = "authors", revision: int | None = None, backend: str = "c", device: str = "cpu",
            compare_c: bool = False) -> dict:
    """The rates of one backend; with `compare_c` the C backend's env rate on the same worlds, its rounds
    interleaved with the first's."""
    from eama.envs import make_env

    kw = dict(num_envs=num_envs, seed=seed, profile=profile, revision=revision, physics__nthread=nthread)
    env = make_env(scenario, physics__backend=backend, device=device, **kw)
    envs = [env] + ([make_env(scenario, **kw)] if compare_c else [])
    tds = [e.rand_action(e.reset()) for e in envs]
    for e, td in zip(envs, tds):
        for _ in range(warmup):
            e.step(td)
        _sync(e)
    # Interleave the rounds on the same worlds so host noise hits all alike; keep medians.
    per_round = max(1, steps // rounds)
    rates = {"env": [], "raw": [], "c": []}
    for _ in range(rounds):
        rates["env"].append(_timed(env, tds[0], per_round, raw=False))
        rates["raw"].append(_timed(env, tds[0], per_round, raw=True))
        if compare_c:
            rates["c"].append(_timed(envs[1], tds[1], per_round, raw=False))
    env_rate, raw_rate = statistics.median(rates["env"]), statistics.median(rates["raw"])
    out = {"scenario": scenario, "profile": profile, "revision": env.cfg.revision, "backend": backend,
           "device": str(env.device), "num_envs": num_envs, "env_steps_per_s": round(env_rate, 1),
           "raw_steps_per_s": round(raw_rate, 1), "ratio": round(env_rate / raw_rate, 3),
           "physics_steps_per_s": round(raw_rate * env.cfg.physics.substeps, 1),
           "peak_rss_mb": round(_peak_rss_mb(), 1), "gpu_used_mb": _gpu_used_mb(device)}
    if compare_c:
        c_rate = statistics.median(rates["c"])
        out.update(c_env_steps_per_s=round(c_rate, 1), warp_over_c=round(env_rate / c_rate, 3))
    return out


def _make_single(scenario: str, seed: int, profile: str = "authors", revision: int | None = None):
    from eama.envs import make_env

    return make_env(scenario, num_envs=1, seed=seed, profile=profile, revision=revision, physics__nthread=1)


def measure_baseline(scenario: str, workers: int, steps: int, seed: int, profile: str = "authors",
                     revision: int | None = None) -> float:
    """env-steps/s of ParallelEnv(workers x single-env instances)."""
    from functools import partial

    from torchrl.envs import ParallelEnv

    env = ParallelEnv(workers, partial(_make_single, scenario, seed, profile, revision))
    try:
        td = env.rand_action(env.reset())
        for _ in range(5):
            env.step(td)
        start = time.perf_counter()
        for _ in range(steps):
            env.step(td)
        return steps * workers / (time.perf_counter() - start)
    finally:
        env.close()


def main(overrides: list[str]) -> None:
    prog = "eama.bench env"
    args = parse_overrides(overrides, DEFAULTS, prog=prog, doc=__doc__.split("\n\n")[0])
    require(prog, args, minimum={"num_envs": 1, "steps": 5, "warmup": 0, "nthread": 1, "baseline_workers": 1,
                                 "baseline_steps": 1}, choices={"physics.backend": ["c", "warp"]})
    require_device(prog, args["device"])
    from eama.envs import parse_scenario

    parse_scenario(args["scenario"])  # ValueError naming the expected form
    revision = args["revision"] or None
    from eama.envs import PROFILES

    if args["profile"] not in PROFILES:
        raise ValueError(f"{prog}: profile={args['profile']!r} unknown; expected one of {list(PROFILES)}")
    PROFILES[args["profile"]].check_revision(revision)
    torch.set_num_threads(1)  # the simulation threads own the cores
    backend, device = args["physics.backend"], args["device"]
    compare = backend == "warp" and device == "cpu"  # the CPU's own engine on the same worlds, same run
    run = lambda scenario, n: measure(scenario, n, args["steps"], args["warmup"], args["seed"],  # noqa: E731
                                      args["nthread"], profile=args["profile"], revision=revision,
                                      backend=backend, device=device, compare_c=compare)
    if args["single"]:  # child mode for the scaling table
        print(json.dumps(run(args["scenario"], args["num_envs"])))
        return
    print(f"machine: {_machine()}")
    result = run(args["scenario"], args["num_envs"])
    print(f"{args['scenario']} ({args['profile']} profile, revision {result['revision']}, {backend} on {result['device']}) "
          f"x {args['num_envs']} envs: env {result['env_steps_per_s']:.0f} steps/s, "
          f"raw {result['raw_steps_per_s']:.0f} steps/s, ratio {result['ratio']:.2f}")
    if compare:
        print(f"C backend, same worlds, rounds interleaved: env {result['c_env_steps_per_s']:.0f} steps/s "
              f"-> warp/c {result['warp_over_c']:.3f}")
    if args["baseline"] and backend == "c":
        base = measure_baseline(args["scenario"], args["baseline_workers"], args["baseline_steps"], args["seed"],
                                args["profile"], revision)
        result["baseline_parallelenv_steps_per_s"] = round(base, 1)
        result["baseline_workers"] = args["baseline_workers"]
        result["speedup_vs_parallelenv"] = round(result["env_steps_per_s"] / base, 2)
        print(f"ParallelEnv({args['baseline_workers']} x single env): {base:.0f} steps/s "
              f"-> eama is {result['speedup_vs_parallelenv']:.1f}x faster")
    if args["scaling"]:
        result["scaling"] = _scaling(args)
    result["machine"] = _machine()
    print(json.dumps(result))


def _scaling(args: dict) -> list[dict]:
    table = []
    cases = [(args["scenario"], n) for n in (64, 128, 256, 512, 1024)]
    cases += [(s, args["num_envs"]) for s in ("2a1b", "3a1b", "4a3b")]
    for scenario, n in cases:
        cmd = [sys.executable, "-m", "eama.bench", "env", "single=true", f"scenario={scenario}", f"num_envs={n}",
               f"steps={args['steps']}", f"nthread={args['nthread']}", f"profile={args['profile']}",
               f"revision={args['revision']}", f"physics.backend={args['physics.backend']}", f"device={args['device']}"]
        child = subprocess.run(cmd, capture_output=True, text=True)  # a process each: its own peak RSS
        if child.returncode != 0:
            last = (child.stderr.strip().splitlines() or ["no output"])[-1]
            raise SystemExit(f"eama.bench env: the scaling case {scenario} x {n} failed (exit {child.returncode}): {last}")
        row = json.loads(child.stdout.strip().splitlines()[-1])
        print(f"  {scenario:>5} x {n:>5}: env {row['env_steps_per_s']:>8.0f}/s raw {row['raw_steps_per_s']:>8.0f}/s "
              f"ratio {row['ratio']:.2f} peak RSS {row['peak_rss_mb']:.0f} MB")
        table.append(row)
    return table
