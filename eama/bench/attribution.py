"""`python -m eama.bench attribution num_envs=1024 steps=50 ...`: seconds and memory per attribution stage.

A paper-size MAT (3 agents, 156 obs dims, 8 action dims, d=64, 1 head, 1 block) with
trained-like random weights on synthetic observations (unit quaternions at the layout's
quaternion indices), so no checkpoint or environment is needed. Memory: the process's peak
RSS after each stage (getrusage, monotone: stages run cheapest first, so growth is the stage's).
"""
from __future__ import annotations

import json
import platform
import resource
import time

import torch

from eama.utils.cli import parse_overrides, require

DEFAULTS = {"num_envs": 1024, "steps": 50, "rule": "riemann_right", "n_agents": 3, "num_bugs": 2, "act_dim": 8,
            "d_model": 64, "stage1_chunk": 8192, "stage3_chunk": 512, "threads": 0, "stages": [1, 2, 3], "seed": 0}


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def main(overrides: list[str]) -> None:
    from eama.attribution.layout import quat_groups
    from eama.attribution.quadrature import RULES
    from eama.attribution.stages import stage1, stage2, stage3
    from eama.attribution.synthetic import paper_obs_dim, perturbed_copy, synthetic_observations
    from eama.models.mat import MultiAgentTransformer

    prog = "eama.bench attribution"
    cfg = parse_overrides(overrides, DEFAULTS, prog=prog, doc=__doc__.split("\n\n")[0])
    require(prog, cfg, minimum={"num_envs": 1, "steps": 1, "n_agents": 1, "num_bugs": 1, "act_dim": 1, "d_model": 1,
                                "stage1_chunk": 1, "stage3_chunk": 1, "threads": 0},
            choices={"rule": list(RULES), "stages": [1, 2, 3]})
    if cfg["threads"]:
        torch.set_num_threads(cfg["threads"])
    n, N, S = cfg["n_agents"], cfg["num_envs"], cfg["steps"]
    obs_dim = paper_obs_dim(n, cfg["num_bugs"], "ants")
    groups = quat_groups(n, cfg["num_bugs"], "ants", obs_dim)
    torch.manual_seed(cfg["seed"])
    init = MultiAgentTransformer(obs_dim, cfg["act_dim"], n, d_model=cfg["d_model"]).eval()
    trained = perturbed_copy(init, gain=1.0, seed=cfg["seed"] + 1).eval()
    obs, base = synthetic_observations(N, n, obs_dim, groups, seed=cfg["seed"])
    result = {"bench": "attribution", "num_envs": N, "steps": S, "rule": cfg["rule"], "n_agents": n,
              "obs_dim": obs_dim, "act_dim": cfg["act_dim"], "d_model": cfg["d_model"],
              "torch_threads": torch.get_num_threads(), "torch": torch.__version__, "machine": platform.machine(),
              "rss_start_mb": round(_rss_mb(), 1), "seconds": {}, "peak_rss_mb_after": {}}
    print(f"attribution bench: N={N} S={S} obs={obs_dim} d={cfg['d_model']} threads={torch.get_num_threads()}")
    order = [s for s in (2, 1, 3) if s in cfg["stages"]]
    for s in order:
        t0 = time.perf_counter()
        if s == 1:
            r = stage1(trained, init, obs, steps=S, rule=cfg["rule"], chunk_size=cfg["stage1_chunk"])
            extra = {"stage1_outputs": n * cfg["act_dim"],
                     "stage1_completeness_max_abs_err": float((r.attr.sum((-1, -2, -3)) - r.gap).abs().max())}
        elif s == 2:
            stage2(trained, obs)
            extra = {}
        else:
            r = stage3(trained, obs, base, quat_groups=groups, steps=S, rule=cfg["rule"],
                       chunk_size=cfg["stage3_chunk"], reduce="mean")
            err = (r.via_q.sum(-1) + r.via_k.sum(-1) - r.gap.mean(0)).abs().max()
            extra = {"stage3_completeness_max_abs_err_of_mean": float(err)}
        dt = time.perf_counter() - t0
        result["seconds"][f"stage{s}"] = round(dt, 3)
        result["peak_rss_mb_after"][f"stage{s}"] = round(_rss_mb(), 1)
        result.update(extra)
        print(f"  stage {s}: {dt:.2f} s, peak RSS so far {_rss_mb():.0f} MB")
    print(json.dumps(result))
