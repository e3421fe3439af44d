"""Run the three stages over many samples in batches and aggregate them.

Means are over samples where the relevant agent is alive: the acting agent for Stage 1 and the
deletion check, the query agent i for Stages 2 and 3 (an eliminated agent's frozen observation
says nothing about a decision). Stage-3 means also leave out samples whose observation IS their
Stage-3 baseline (t = 0 of an episode: every Stage-3 attribution is exactly zero there, so they
would only dilute the means); `count_stage3` / diagnostics say how many remain. Everything
accumulates as sums and counts, so memory does not grow with the number of samples and batches can come from any number of episodes.
"""
from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from eama.attribution.stages import deletion_check, stage1, stage2, stage3
from eama.models.mat import MultiAgentTransformer


@dataclass
class StageSettings:
    steps: int = 50
    rule: str = "riemann_right"
    stage1_chunk: int = 8192  # path points per forward
    stage3_chunk: int = 512
    batch_size: int = 1024  # samples per stage call
    deletion_k: Sequence[int] = (1, 2, 3)  # k > the number of logits is skipped
    deletion_random: int = 8
    stage3: bool = True

    def __post_init__(self):
        for name in ("steps", "stage1_chunk", "stage3_chunk", "batch_size", "deletion_random"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        ks = self.deletion_k
        if not isinstance(ks, (list, tuple)) or any(isinstance(k, bool) or not isinstance(k, int) or k < 1 for k in ks):
            raise ValueError(f"deletion_k must be a list of integers >= 1 (empty: no deletion check), got {ks!r}")


@dataclass
class Aggregate:
    """Running sums of every output; `arrays()` turns them into means."""

    model: MultiAgentTransformer
    s1_sum: torch.Tensor = None
    s1_count: torch.Tensor = None
    c_sum: torch.Tensor = None
    c_abs_sum: torch.Tensor = None
    w_sum: torch.Tensor = None
    w0_sum: torch.Tensor = None
    q_count: torch.Tensor = None
    s3_count: torch.Tensor = None
    s3_at_baseline: int = 0
    s3_q_sum: torch.Tensor = None
    s3_k_sum: torch.Tensor = None
    s3_gap_sum: torch.Tensor = None
    s1_err: float = 0.0
    s1_gap_max: float = 0.0
    deletion: dict = field(default_factory=dict)
    n_samples: int = 0

    def __post_init__(self):
        m = self.model
        h, n, A, dk, F = m.n_heads, m.n_agents, m.act_dim, m.d_k, m.obs_dim
        z = lambda *s: torch.zeros(*s, dtype=torch.float64)  # noqa: E731
        self.s1_sum, self.s1_count = z(n, A, h, n, n), z(n)
        self.c_sum, self.c_abs_sum, self.w_sum, self.w0_sum = z(h, n, n, dk), z(h, n, n, dk), z(h, n, n), z(h, n, n)
        self.q_count, self.s3_count = z(n), z(n)
        self.s3_q_sum, self.s3_k_sum, self.s3_gap_sum = z(h, n, n, dk, F), z(h, n, n, dk, F), z(h, n, n, dk)

    def add(self, trained, init, obs, baseline, alive, cfg: StageSettings, quat_groups=None, timer=None):
        alive = alive.to(torch.float64)
        tick = timer or (lambda name: _Null())
        with tick("stage1"):
            s1 = stage1(trained, init, obs, steps=cfg.steps, rule=cfg.rule, chunk_size=cfg.stage1_chunk)
        a1 = s1.attr.to(torch.float64)
        self.s1_sum += torch.einsum("ma,maxhij->axhij", alive, a1)
        self.s1_count += alive.sum(0)
        err = (a1.sum((-1, -2, -3)) - s1.gap.to(torch.float64)).abs()
        self.s1_err = max(self.s1_err, float(err.max()))
        self.s1_gap_max = max(self.s1_gap_max, float(s1.gap.abs().max()))
        with tick("stage2"):
            c = stage2(trained, obs).to(torch.float64)
        self.c_sum += torch.einsum("mi,mhijk->hijk", alive, c)
        self.c_abs_sum += torch.einsum("mi,mhijk->hijk", alive, c.abs())
        self.w_sum += torch.einsum("mi,mhij->hij", alive, s1.logits.to(torch.float64))
        self.w0_sum += torch.einsum("mi,mhij->hij", alive, s1.baseline_logits.to(torch.float64))
        self.q_count += alive.sum(0)
        if cfg.stage3:
            moved = (obs != baseline).flatten(1).any(1)  # False: the sample is its own baseline (t = 0)
            self.s3_at_baseline += int((~moved).sum())
            w3 = alive * moved.to(torch.float64).unsqueeze(1)
            self.s3_count += w3.sum(0)
            with tick("stage3"):
                s3 = stage3(trained, obs, baseline, quat_groups=quat_groups, steps=cfg.steps, rule=cfg.rule,
                            chunk_size=cfg.stage3_chunk, reduce="sum", query_weight=w3.to(obs.dtype))
            self.s3_q_sum += s3.via_q.to(torch.float64)
            self.s3_k_sum += s3.via_k.to(torch.float64)
            self.s3_gap_sum += torch.einsum("mi,mhijk->hijk", w3, s3.gap.to(torch.float64))
        with tick("deletion"):
            for k in cfg.deletion_k:
                if k > s1.logits[0].numel():
                    continue
                d = deletion_check(trained, s1, obs, k=k, n_random=cfg.deletion_random, seed=self.n_samples,
                                   alive=alive.bool())
                z = np.zeros(trained.n_agents)
                acc = self.deletion.setdefault(k, {"top": z.copy(), "rand": z.copy(), "beats": z.copy(), "n": z.copy(),
                                                   "n_top": z.copy(), "n_rand": z.copy(), "eligible": z.copy()})
                for a in d["per_agent"]:  # means over the rows where the acting agent is alive
                    c, i = a["count"], a["agent"]
                    acc["n"][i] += c
                    acc["eligible"][i] = a["eligible"]
                    if c and math.isfinite(a["top_k_change"]):
                        acc["top"][i] += a["top_k_change"] * c
                        acc["n_top"][i] += c
                    if c and math.isfinite(a["random_k_change"]):  # NaN: fewer than k eligible logits outside the top-k
                        acc["rand"][i] += a["random_k_change"] * c
                        acc["beats"][i] += a["frac_top_beats_random"] * c
                        acc["n_rand"][i] += c
        self.n_samples += obs.shape[0]

    def arrays(self) -> dict[str, np.ndarray]:
        c1 = self.s1_count.clamp_min(1)
        cq = self.q_count.clamp_min(1)
        c3 = self.s3_count.clamp_min(1)
        per_i4 = cq.reshape(1, -1, 1, 1)
        out = {
            "stage1": self.s1_sum / c1.reshape(-1, 1, 1, 1, 1),  # [n act, A, h, n i, n j]
            "stage2": self.c_sum / per_i4,  # [h, i, j, dk] signed mean of c_ij
            "stage2_abs": self.c_abs_sum / per_i4,
            "logits": self.w_sum / cq.reshape(1, -1, 1),
            "baseline_logits": self.w0_sum / cq.reshape(1, -1, 1),
            "stage3_via_q": self.s3_q_sum / c3.reshape(1, -1, 1, 1, 1),  # to agent i's obs
            "stage3_via_k": self.s3_k_sum / c3.reshape(1, -1, 1, 1, 1),  # to agent j's obs
            "stage3_gap": self.s3_gap_sum / c3.reshape(1, -1, 1, 1),
            "count_acting": self.s1_count, "count_query": self.q_count, "count_stage3": self.s3_count,
        }
        return {k: v.numpy() for k, v in out.items()}

    def diagnostics(self) -> dict:
        a = self.arrays()
        s3_err = np.abs(a["stage3_via_q"].sum(-1) + a["stage3_via_k"].sum(-1) - a["stage3_gap"]).max()
        def mean(total, n):  # NaN where nothing was accumulated (none alive, or no random draw possible)
            return np.where(n > 0, total / np.maximum(n, 1), np.nan).tolist()

        dele = {}
        for k, acc in self.deletion.items():
            dele[str(k)] = {"top_k_change": mean(acc["top"], acc["n_top"]),
                            "random_k_change": mean(acc["rand"], acc["n_rand"]),
                            "frac_top_beats_random": mean(acc["beats"], acc["n_rand"]), "count": acc["n"].tolist(),
                            "eligible_logits": acc["eligible"].astype(int).tolist(),
                            "random_pool": np.maximum(acc["eligible"] - k, 0).astype(int).tolist()}
        return {"samples": self.n_samples,
                "stage3_samples_at_baseline_left_out": self.s3_at_baseline,
                "stage1_completeness_max_abs_err": self.s1_err, "stage1_max_abs_gap": self.s1_gap_max,
                "stage3_completeness_max_abs_err_of_mean": float(s3_err),
                "stage3_max_abs_gap_of_mean": float(np.abs(a["stage3_gap"]).max()),
                "deletion": dele}


class _Null:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


def run_batches(trained, init, obs, baseline, alive, cfg: StageSettings, quat_groups=None, progress=None,
                timer=None) -> Aggregate:
    """Aggregate over samples obs/baseline [M, n, F], alive [M, n], `cfg.batch_size` at a time."""
    agg = Aggregate(trained)
    M = obs.shape[0]
    for start in range(0, M, cfg.batch_size):
        sl = slice(start, start + cfg.batch_size)
        agg.add(trained, init, obs[sl], baseline[sl], alive[sl], cfg, quat_groups, timer)
        if progress is not None:
            progress.update(min(cfg.batch_size, M - start))
    return agg


def save_npz(path, arrays: dict, meta: dict) -> None:
    np.savez_compressed(path, **arrays, meta=np.array(json.dumps(meta, default=_jsonable)))


def load_npz(path) -> tuple[dict, dict]:
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "meta"}
        meta = json.loads(str(z["meta"]))
    return arrays, meta


def _jsonable(x):
    if isinstance(x, (np.integer, np.floating)):
        return x.item()
    if isinstance(x, (np.ndarray, torch.Tensor)):
        return x.tolist()
    if isinstance(x, float) and math.isnan(x):
        return None
    return str(x)
