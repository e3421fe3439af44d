"""Tiny synthetic MAT checkpoints and observations, for tests, notebooks and benchmarks
(no environment or training run needed)."""
from __future__ import annotations

import copy
from pathlib import Path

import torch

from eama.models.mat import MultiAgentTransformer
from eama.storage.checkpoint import FORMAT, mat_checkpoint

SCENARIOS = {"2a1b": (2, 1), "3a1b": (3, 1), "3a2b": (3, 2)}


def scenario_sizes(scenario: str) -> tuple[int, int]:
    """(num_ants, num_bugs) of a scenario name like '3a2b'."""
    import re
    m = re.fullmatch(r"(\d+)a(\d+)b", scenario)
    if not m:
        raise ValueError(f"scenario must look like '3a2b' (ants 'a' bugs 'b'), got {scenario!r}")
    return int(m.group(1)), int(m.group(2))


def paper_obs_dim(num_ants: int, num_bugs: int, team: str = "ants") -> int:
    """Observation size of the paper's layout (A.7): self block + one block per other agent."""
    self_size = {"ants": 32, "bugs": 40}[team]
    other_ants = num_ants - (team == "ants")
    other_bugs = num_bugs - (team == "bugs")
    return self_size + 27 * other_ants + 35 * other_bugs


def perturbed_copy(model: MultiAgentTransformer, gain: float = 0.6, seed: int = 1) -> MultiAgentTransformer:
    """A 'trained-like' copy: every weight matrix re-drawn orthogonal with `gain`, biases ~N(0, 0.05),
    so attention logits are O(1) instead of the init's ~1e-4."""
    out = copy.deepcopy(model)
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, p in out.named_parameters():
            if p.dim() == 2:
                w = torch.empty_like(p)
                torch.nn.init.orthogonal_(w, gain=gain, generator=g)
                p.copy_(w)
            elif name.endswith("bias"):
                p.copy_(torch.randn(p.shape, generator=g) * 0.05)
    return out


def synthetic_observations(n_envs: int, n_agents: int, obs_dim: int, quat_groups=(), seed: int = 0,
                           dtype=torch.float32) -> tuple[torch.Tensor, torch.Tensor]:
    """(obs, baseline_obs) [n_envs, n_agents, obs_dim], Gaussian, with unit quaternions at quat_groups."""
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(2, n_envs, n_agents, obs_dim, generator=g, dtype=dtype)
    for grp in quat_groups:
        idx = list(grp)
        q = obs[..., idx]
        obs[..., idx] = q / q.norm(dim=-1, keepdim=True)
    return obs[0], obs[1]


def synthetic_checkpoint(path: str | Path | None = None, scenario: str = "3a2b", d_model: int = 16,
                         obs_dim: int | None = None, seed: int = 0, gain: float = 0.6) -> dict:
    """An untrained MAT as `init_model_state` and a perturbed copy as `model_state` for both teams
    (ants act_dim 8, bugs 12), in the project checkpoint format; saved to `path` if given."""
    num_ants, num_bugs = scenario_sizes(scenario)
    teams = {}
    for t, (n, act) in {"ants": (num_ants, 8), "bugs": (num_bugs, 12)}.items():
        torch.manual_seed(seed + (t == "bugs"))
        od = obs_dim or paper_obs_dim(num_ants, num_bugs, t)
        init = MultiAgentTransformer(od, act, n, d_model=d_model)
        trained = perturbed_copy(init, gain=gain, seed=seed + 10)
        teams[t] = mat_checkpoint(trained, init, scenario, num_ants, num_bugs, team=t)["teams"][t]
    ckpt = {"format": FORMAT, "scenario": scenario, "num_ants": num_ants, "num_bugs": num_bugs,
            "config": {"synthetic": True, "seed": seed}, "teams": teams}
    if path is not None:
        torch.save(ckpt, path)
    return ckpt
