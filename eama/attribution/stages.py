"""The three attribution stages on a MultiAgentTransformer, from observation tensors.

Stage 1: IG of each pre-softmax logit w_ij (encoder block 0) to each action dim of each agent;
         baseline = the init-parameter network's logits on the same observations; linear path.
Stage 2: c_ij[d] = q_i[d] * k_j[d] / sqrt(d_k), whose sum over d is w_ij.
Stage 3: IG from observations to every c_ij[d], written with the product rule:
         dc/dalpha = (k_j * dq_i/dalpha + q_i * dk_j/dalpha) / sqrt(d_k).
         q_i depends only on obs_i and k_j only on obs_j (per-agent embedding), so
         `via_q` attributes to agent i's (the query's) observation and `via_k` to agent j's
         (the key's); for i == j both land on the same observation and add up.

Index conventions: arrays are 0-based everywhere ([..., h, i, j, ...] = query agent i, key j);
labels in figures/summaries use the paper's 1-based w_{i+1, j+1}.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from eama.attribution.ig import endpoint_gap, integrated_gradients, path_chunks
from eama.attribution.paths import LinearPath, SlerpPath
from eama.models.mat import MultiAgentTransformer


def _check_obs(model: MultiAgentTransformer, obs: torch.Tensor, what: str = "obs") -> None:
    if obs.dim() != 3 or obs.shape[1:] != (model.n_agents, model.obs_dim):
        raise ValueError(f"{what} must be [N, n_agents={model.n_agents}, obs_dim={model.obs_dim}], "
                         f"got {tuple(obs.shape)}")


# -- Stage 1 --------------------------------------------------------------------------------
@dataclass
class Stage1Result:
    attr: torch.Tensor  # [N, n(acting agent), act_dim, h, n(query i), n(key j)]
    logits: torch.Tensor  # [N, h, n, n] trained logits
    baseline_logits: torch.Tensor  # [N, h, n, n] init-network logits
    gap: torch.Tensor  # [N, n, act_dim]: a(obs; trained logits) - a(obs; init logits)

    @property
    def mean(self) -> torch.Tensor:
        """Mean over the N samples: [n, act_dim, h, n, n]."""
        return self.attr.mean(0)


def stage1_forward(model: MultiAgentTransformer):
    """g(w; obs) = deterministic actions with block-0 logits replaced by w, flattened [m, n*act]."""
    return lambda w, obs: model.deterministic_actions(obs, logits_override=w).flatten(1)


def stage1(model: MultiAgentTransformer, init_model: MultiAgentTransformer, obs: torch.Tensor, *,
           steps: int = 50, rule: str = "riemann_right", chunk_size: int | None = 8192) -> Stage1Result:
    _check_obs(model, obs)
    with torch.no_grad():
        w = model.encode(obs).logits
        w0 = init_model.encode(obs).logits
    f = stage1_forward(model)
    attr = integrated_gradients(f, w, w0, extra=(obs,), path=LinearPath(), rule=rule, steps=steps,
                                chunk_size=chunk_size)
    n, A = model.n_agents, model.act_dim
    attr = attr.reshape(obs.shape[0], n, A, *w.shape[1:])
    gap = endpoint_gap(f, w, w0, extra=(obs,)).reshape(obs.shape[0], n, A)
    return Stage1Result(attr, w, w0, gap)


# -- Stage 2 --------------------------------------------------------------------------------
def stage2(model: MultiAgentTransformer, obs: torch.Tensor) -> torch.Tensor:
    """c [N, h, n(i), n(j), d_k] with c.sum(-1) == logits."""
    _check_obs(model, obs)
    with torch.no_grad():
        enc = model.encode(obs)
    return enc.q.unsqueeze(-2) * enc.k.unsqueeze(-3) / math.sqrt(model.d_k)


def top_dims(c_mean: torch.Tensor, k: int = 3, by: str = "abs") -> torch.Tensor:
    """Indices [..., k] of the k largest dims of c_mean [..., d] by 'abs' or 'signed' value."""
    if by not in ("abs", "signed"):
        raise ValueError(f"by must be 'abs' or 'signed', got {by!r}")
    score = c_mean.abs() if by == "abs" else c_mean
    return score.topk(min(k, c_mean.shape[-1]), dim=-1).indices


# -- Stage 3 --------------------------------------------------------------------------------
@dataclass
class Stage3Result:
    via_q: torch.Tensor  # [(N,) h, i, j, d_k, obs_dim]: to agent i's observation (through q_i)
    via_k: torch.Tensor  # [(N,) h, i, j, d_k, obs_dim]: to agent j's observation (through k_j)
    gap: torch.Tensor  # [N, h, i, j, d_k]: c(obs) - c(baseline obs) per sample
    reduced: bool  # True: via_* are reduced (mean or sum) over the N samples (no leading N)

    def total(self) -> torch.Tensor:
        """via_q + via_k: only meaningful on the diagonal i == j (same agent's observation)."""
        return self.via_q + self.via_k


def _check_stage3(model: MultiAgentTransformer, obs: torch.Tensor, baseline_obs: torch.Tensor, reduce: str,
                  query_weight: torch.Tensor | None) -> None:
    _check_obs(model, obs)
    _check_obs(model, baseline_obs, "baseline_obs")
    if reduce not in ("mean", "sum", "none"):
        raise ValueError(f"reduce must be 'mean', 'sum' or 'none', got {reduce!r}")
    N = obs.shape[0]
    if query_weight is not None and query_weight.shape != (N, model.n_agents):
        raise ValueError(f"query_weight must be [N={N}, n_agents={model.n_agents}], got {tuple(query_weight.shape)}")


def _qk_along_path(model: MultiAgentTransformer, ch, Wq: torch.Tensor, Wk: torch.Tensor, dtype: torch.dtype):
    """For one chunk of path points: q, k [m, h, n, dk] of block 0 and their derivatives along the
    path per observation feature, gq, gk [m, h, n, dk, F] (through the block-0 input's Jacobian)."""
    att, d = model.encoder.blocks[0].attn, model.d_model
    pts = ch.gamma.detach().requires_grad_(True)
    with torch.enable_grad():
        x = model.attention_input(pts)  # [m, n, d]; row (m, a) depends on pts[m, a] only
        jx = torch.stack([torch.autograd.grad(x[..., e].sum(), pts, retain_graph=e < d - 1)[0]
                          for e in range(d)], dim=-2)  # [m, n, d, F] = dx_a / dobs_a
    x = x.detach()
    q = att.split_heads(att.q_proj(x)).detach().to(dtype)  # [m, h, n, dk]
    k = att.split_heads(att.k_proj(x)).detach().to(dtype)
    # directional derivative per feature along the path, pushed through the projections
    jd = jx * ch.dgamma.unsqueeze(-2)  # [m, n, d, F]
    gq = torch.einsum("hkd,madf->mhakf", Wq, jd)  # [m, h, n, dk, F]
    gk = torch.einsum("hkd,madf->mhakf", Wk, jd)
    return q, k, gq, gk


def stage3(model: MultiAgentTransformer, obs: torch.Tensor, baseline_obs: torch.Tensor, *,
           quat_groups: Sequence[Sequence[int]] | None = None, steps: int = 50, rule: str = "riemann_right",
           chunk_size: int | None = 512, reduce: str = "mean",
           query_weight: torch.Tensor | None = None) -> Stage3Result:
    """IG from observations to the per-dim products c_ij[d].

    baseline_obs: [N, n, obs_dim] (e.g. each agent's observation at the start of its episode).
    quat_groups: 4-index groups of the observation vector interpolated by slerp (others linearly).
    Cost: d_model backward passes per chunk for the Jacobian of the block-0 input, mapped to
    q and k by their (linear) projections, then one einsum for all pairs, dims and features.
    reduce: "mean" / "sum" over samples on the fly (memory independent of N) or "none" (per sample).
    query_weight: optional [N, n] weights of sample m for query agent i's rows (e.g. alive
    flags); "mean" then divides row i by the sum of its weights.
    """
    _check_stage3(model, obs, baseline_obs, reduce, query_weight)
    att = model.encoder.blocks[0].attn
    N, h, n, dk, F, d = obs.shape[0], model.n_heads, model.n_agents, model.d_k, model.obs_dim, model.d_model
    dtype = obs.dtype
    qw = None if query_weight is None else query_weight.to(dtype)
    shape = (h, n, n, dk, F)
    via_q = torch.zeros((N, *shape) if reduce == "none" else shape, dtype=dtype)
    via_k = torch.zeros_like(via_q)
    Wq = att.q_proj.weight.detach().to(dtype).reshape(h, dk, d)
    Wk = att.k_proj.weight.detach().to(dtype).reshape(h, dk, d)
    path = SlerpPath(quat_groups) if quat_groups else LinearPath()
    scale = 1.0 / math.sqrt(dk)
    for ch in path_chunks(obs, baseline_obs, path, rule, steps, chunk_size):
        q, k, gq, gk = _qk_along_path(model, ch, Wq, Wk, dtype)
        wk = k * (ch.weight * scale).reshape(-1, 1, 1, 1)
        wq = q * (ch.weight * scale).reshape(-1, 1, 1, 1)
        if qw is not None:  # weight rows of query agent i (the i index of both terms)
            gq = gq * qw[ch.sample].reshape(-1, 1, n, 1, 1)
            wq = wq * qw[ch.sample].reshape(-1, 1, n, 1)
        if reduce != "none":
            via_q += torch.einsum("mhjk,mhikf->hijkf", wk, gq)
            via_k += torch.einsum("mhik,mhjkf->hijkf", wq, gk)
        else:
            via_q.index_add_(0, ch.sample, torch.einsum("mhjk,mhikf->mhijkf", wk, gq))
            via_k.index_add_(0, ch.sample, torch.einsum("mhik,mhjkf->mhijkf", wq, gk))
    if reduce == "mean":
        denom = (torch.full((n,), float(N), dtype=dtype) if qw is None else qw.sum(0)).clamp_min(1e-12)
        via_q /= denom.reshape(1, n, 1, 1, 1)
        via_k /= denom.reshape(1, n, 1, 1, 1)
    gap = stage2(model, obs) - stage2(model, baseline_obs)
    return Stage3Result(via_q, via_k, gap.to(dtype), reduce != "none")


# -- deletion check -------------------------------------------------------------------------
def action_logit_mask(model: MultiAgentTransformer, agent: int) -> torch.Tensor:
    """[h, n(i), n(j)] bool: the encoder-block-0 logits that agent `agent`'s deterministic action
    can depend on at all.

    Decoding is causal: agent a's action is a function of the encoder outputs rep_0..rep_a (its own
    and, through the actions of agents < a, theirs). With one encoder block rep_i depends on logit
    row i only (the softmax over j of w_i.), so only rows i <= a (every key j, every head) can
    move agent a's action; replacing w_ij with i > a changes it by exactly 0. With n_blocks > 1
    the later encoder blocks mix all rows, so every logit can matter."""
    h, n = model.n_heads, model.n_agents
    if not 0 <= agent < n:
        raise ValueError(f"agent must be in [0, {n - 1}], got {agent}")
    mask = torch.zeros(h, n, n, dtype=torch.bool)
    if model.n_blocks == 1:
        mask[:, :agent + 1] = True
    else:
        mask[:] = True
    return mask


@dataclass
class DeletionSets:
    """The logits the deletion check replaces for one acting agent, as [.., N, L] masks over the
    flattened [h, n, n] logits (True = replaced by its baseline value)."""
    eligible: torch.Tensor  # [L]: logits that can affect the agent's action (action_logit_mask)
    top: torch.Tensor | None  # [N, L]: the k eligible logits with the largest |IG|; None if k > eligible
    random: torch.Tensor | None  # [n_random, N, L]: k eligible non-top logits per draw; None if too few


def deletion_sets(model: MultiAgentTransformer, s1: Stage1Result, agent: int, k: int, n_random: int,
                  generator: torch.Generator) -> DeletionSets:
    """Top-k and random-k sets for `agent`, both drawn from the logits that can affect its action
    (rows i <= agent with one encoder block; see action_logit_mask). Random sets exclude the top-k
    of the same sample, so the comparison is top-k against k other logits that could matter.
    A logit outside the eligible set has an exactly-zero attribution and an exactly-zero effect, so
    drawing it would only pull the random baseline towards zero."""
    N = s1.logits.shape[0]
    eligible = action_logit_mask(model, agent).flatten()
    L, E = eligible.numel(), int(eligible.sum())
    if k > E:
        return DeletionSets(eligible, None, None)
    imp = s1.attr[:, agent].abs().sum(1).reshape(N, L).masked_fill(~eligible, float("-inf"))
    top = torch.zeros(N, L, dtype=torch.bool)
    top.scatter_(1, imp.topk(k, dim=1).indices, True)
    if E - k < k:
        return DeletionSets(eligible, top, None)
    pool = eligible & ~top  # [N, L], E - k per row
    rand = torch.zeros(n_random, N, L, dtype=torch.bool)
    for r in range(n_random):  # uniform k-subset of the pool: the k smallest uniforms among pool entries
        u = torch.rand(N, L, generator=generator).masked_fill(~pool, 2.0)
        rand[r].scatter_(1, u.argsort(1)[:, :k], True)
    return DeletionSets(eligible, top, rand)


def deletion_check(model: MultiAgentTransformer, s1: Stage1Result, obs: torch.Tensor, k: int = 1,
                   n_random: int = 8, seed: int = 0, alive: torch.Tensor | None = None) -> dict:
    """Replace, per sample and acting agent, the k logits with the largest Stage-1 |IG| (summed
    over action dims) by their baseline values, and compare the change of that agent's action
    (L2) with replacing k other logits chosen at random (n_random draws). Both sets come from the
    logits that can affect that agent's action (`action_logit_mask`: rows i <= a; decoding is
    causal), and the random ones exclude the top-k. A faithful attribution gives top-k changes
    larger than random ones.

    Per agent: `eligible` (logits that can affect it) and `random_pool` (eligible minus k). With
    k > eligible every change is NaN; with fewer than k logits in the pool the random change and
    `frac_top_beats_random` are NaN (e.g. agent 0 of a 1-head team has n eligible logits, so k = 2
    of 3 agents leaves 1).

    alive: optional [N, n] flags; agent a's means are over the samples where it is alive (as the
    stage means are), and `count` says how many; with none alive its changes are NaN."""
    N, n = obs.shape[0], model.n_agents
    w, w0 = s1.logits, s1.baseline_logits
    L = w[0].numel()
    if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= L:
        raise ValueError(f"k must be an integer in [1, {L}] (number of logits), got {k!r}")
    if isinstance(n_random, bool) or not isinstance(n_random, int) or n_random < 1:
        raise ValueError(f"n_random must be an integer >= 1, got {n_random!r}")
    if alive is not None and alive.shape != (N, n):
        raise ValueError(f"alive must be [N={N}, n_agents={n}], got {tuple(alive.shape)}")
    keep_rows = torch.ones(N, n, dtype=torch.bool) if alive is None else alive.bool()
    g = torch.Generator().manual_seed(seed)
    nan = float("nan")
    with torch.no_grad():
        a_full = model.deterministic_actions(obs, logits_override=w)

        def change(mask, agent):  # mask [N, L] True = replaced by baseline
            ws = torch.where(mask.reshape(w.shape), w0, w)
            return (model.deterministic_actions(obs, logits_override=ws)[:, agent] - a_full[:, agent]).norm(dim=-1)

        out = {"k": k, "n_random": n_random, "per_agent": []}
        for agent in range(n):
            sets = deletion_sets(model, s1, agent, k, n_random, g)
            rows = keep_rows[:, agent]
            E = int(sets.eligible.sum())
            res = {"agent": agent, "count": int(rows.sum()), "eligible": E, "random_pool": max(E - k, 0),
                   "top_k_change": nan, "random_k_change": nan, "frac_top_beats_random": nan}
            if sets.top is not None:
                c_top = change(sets.top, agent)[rows]
                res["top_k_change"] = float(c_top.mean())
                if sets.random is not None:
                    c_rand = torch.stack([change(m, agent) for m in sets.random])[:, rows]
                    res["random_k_change"] = float(c_rand.mean())
                    res["frac_top_beats_random"] = float((c_top.unsqueeze(0) > c_rand).float().mean())
            out["per_agent"].append(res)
    return out
