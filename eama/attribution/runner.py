"""Run the attribution stages over many samples in batches and aggregate them.

The stages are a registry (`STAGES`, `register_stage`): each is a class that accumulates one
kind of result over batches. It declares `name`, the earlier stages' per-batch results it reads
(`requires`) and the arrays it writes (`outputs`); `Aggregate` runs every registered stage in
order on each batch and hands later stages the earlier ones' results (`Batch.results[name]`).
Built in: stage1 (logits IG), stage2 (q*k products; reads stage1's logits), stage3
(observation IG) and the deletion check (reads stage1). A new stage is one class with
`@register_stage`; its arrays land in the .npz beside the others and its diagnostics in meta.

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
from typing import Any, ClassVar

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


# -- the stage contract and registry ---------------------------------------------------------
@dataclass
class Batch:
    """What a stage sees of one batch: the models, the samples, the settings, and the per-batch
    results of the stages before it (`results[name]`, whatever their `add` returned)."""
    trained: MultiAgentTransformer
    init: MultiAgentTransformer
    obs: torch.Tensor  # [m, n, F]
    baseline: torch.Tensor  # [m, n, F] Stage-3 baseline observations
    alive: torch.Tensor  # [m, n] float64 alive flags
    settings: StageSettings
    quat_groups: Any = None
    offset: int = 0  # samples seen before this batch (e.g. a seed that differs per batch)
    results: dict = field(default_factory=dict)


class Stage:
    """One attribution stage: an accumulator over batches. Subclass, set the class attributes,
    implement `add` (return the per-batch result later stages may read, or None), `arrays` (means
    named as in `outputs`) and optionally `diagnostics`, then `@register_stage`."""

    name: ClassVar[str] = ""
    requires: ClassVar[tuple[str, ...]] = ()  # earlier stages whose per-batch results `add` reads
    outputs: ClassVar[tuple[str, ...]] = ()  # array names `arrays()` returns

    def __init__(self, model: MultiAgentTransformer, settings: StageSettings):
        self.model, self.settings = model, settings

    def add(self, batch: Batch) -> Any:
        raise NotImplementedError

    def arrays(self) -> dict[str, torch.Tensor | np.ndarray]:
        raise NotImplementedError

    def diagnostics(self, arrays: dict[str, np.ndarray]) -> dict:
        """Scalars for meta["diagnostics"] (flat, merged with the other stages'); `arrays`: all
        stages' arrays of this aggregate."""
        return {}


STAGES: dict[str, type[Stage]] = {}  # run in insertion order


def register_stage(cls: type[Stage]) -> type[Stage]:
    """Add a Stage subclass to the registry (a class decorator). Its `requires` must name stages
    registered before it and its `outputs` must not collide with theirs."""
    if not (isinstance(cls, type) and issubclass(cls, Stage)) or not cls.name:
        raise ValueError(f"a stage must be a Stage subclass with a name, got {cls!r}")
    if cls.name in STAGES:
        raise ValueError(f"stage {cls.name!r} is already registered")
    missing = [r for r in cls.requires if r not in STAGES]
    if missing:
        raise ValueError(f"stage {cls.name!r} requires {missing}, which are not registered before it; "
                         f"registered: {list(STAGES)}")
    taken = {o: s.name for s in STAGES.values() for o in s.outputs}
    clash = [o for o in cls.outputs if o in taken]
    if clash:
        raise ValueError(f"stage {cls.name!r} outputs {clash}, already written by {[taken[o] for o in clash]}")
    STAGES[cls.name] = cls
    return cls


def _z(*s):
    return torch.zeros(*s, dtype=torch.float64)


@register_stage
class Stage1(Stage):
    """IG of each block-0 logit w_ij to each action dim, mean over samples where the acting agent is alive."""
    name = "stage1"
    outputs = ("stage1", "count_acting")

    def __init__(self, model, settings):
        super().__init__(model, settings)
        h, n, A = model.n_heads, model.n_agents, model.act_dim
        self.s1_sum, self.s1_count = _z(n, A, h, n, n), _z(n)
        self.s1_err, self.s1_gap_max = 0.0, 0.0

    def add(self, b):
        st = b.settings
        s1 = stage1(b.trained, b.init, b.obs, steps=st.steps, rule=st.rule, chunk_size=st.stage1_chunk)
        a1 = s1.attr.to(torch.float64)
        self.s1_sum += torch.einsum("ma,maxhij->axhij", b.alive, a1)
        self.s1_count += b.alive.sum(0)
        err = (a1.sum((-1, -2, -3)) - s1.gap.to(torch.float64)).abs()
        self.s1_err = max(self.s1_err, float(err.max()))
        self.s1_gap_max = max(self.s1_gap_max, float(s1.gap.abs().max()))
        return s1

    def arrays(self):
        c1 = self.s1_count.clamp_min(1)
        return {"stage1": self.s1_sum / c1.reshape(-1, 1, 1, 1, 1),  # [n act, A, h, n i, n j]
                "count_acting": self.s1_count}

    def diagnostics(self, arrays):
        return {"stage1_completeness_max_abs_err": self.s1_err, "stage1_max_abs_gap": self.s1_gap_max}


@register_stage
class Stage2(Stage):
    """c_ij[d] = q_i[d] k_j[d] / sqrt(d_k), signed and |.| means, with the trained and init logits."""
    name = "stage2"
    requires = ("stage1",)  # its logits and baseline logits
    outputs = ("stage2", "stage2_abs", "logits", "baseline_logits", "count_query")

    def __init__(self, model, settings):
        super().__init__(model, settings)
        h, n, dk = model.n_heads, model.n_agents, model.d_k
        self.c_sum, self.c_abs_sum, self.w_sum, self.w0_sum = _z(h, n, n, dk), _z(h, n, n, dk), _z(h, n, n), _z(h, n, n)
        self.q_count = _z(n)

    def add(self, b):
        s1 = b.results["stage1"]
        c = stage2(b.trained, b.obs).to(torch.float64)
        self.c_sum += torch.einsum("mi,mhijk->hijk", b.alive, c)
        self.c_abs_sum += torch.einsum("mi,mhijk->hijk", b.alive, c.abs())
        self.w_sum += torch.einsum("mi,mhij->hij", b.alive, s1.logits.to(torch.float64))
        self.w0_sum += torch.einsum("mi,mhij->hij", b.alive, s1.baseline_logits.to(torch.float64))
        self.q_count += b.alive.sum(0)
        return c

    def arrays(self):
        cq = self.q_count.clamp_min(1)
        per_i4 = cq.reshape(1, -1, 1, 1)
        return {"stage2": self.c_sum / per_i4,  # [h, i, j, dk] signed mean of c_ij
                "stage2_abs": self.c_abs_sum / per_i4,
                "logits": self.w_sum / cq.reshape(1, -1, 1),
                "baseline_logits": self.w0_sum / cq.reshape(1, -1, 1),
                "count_query": self.q_count}


@register_stage
class Stage3(Stage):
    """IG from observations to every c_ij[d] (q- and k-terms apart); zeros with settings.stage3 off."""
    name = "stage3"
    outputs = ("stage3_via_q", "stage3_via_k", "stage3_gap", "count_stage3")

    def __init__(self, model, settings):
        super().__init__(model, settings)
        h, n, dk, F = model.n_heads, model.n_agents, model.d_k, model.obs_dim
        self.s3_count, self.s3_at_baseline = _z(n), 0
        self.s3_q_sum, self.s3_k_sum, self.s3_gap_sum = _z(h, n, n, dk, F), _z(h, n, n, dk, F), _z(h, n, n, dk)

    def add(self, b):
        st = b.settings
        if not st.stage3:
            return None
        moved = (b.obs != b.baseline).flatten(1).any(1)  # False: the sample is its own baseline (t = 0)
        self.s3_at_baseline += int((~moved).sum())
        w3 = b.alive * moved.to(torch.float64).unsqueeze(1)
        self.s3_count += w3.sum(0)
        s3 = stage3(b.trained, b.obs, b.baseline, quat_groups=b.quat_groups, steps=st.steps, rule=st.rule,
                    chunk_size=st.stage3_chunk, reduce="sum", query_weight=w3.to(b.obs.dtype))
        self.s3_q_sum += s3.via_q.to(torch.float64)
        self.s3_k_sum += s3.via_k.to(torch.float64)
        self.s3_gap_sum += torch.einsum("mi,mhijk->hijk", w3, s3.gap.to(torch.float64))
        return s3

    def arrays(self):
        c3 = self.s3_count.clamp_min(1)
        return {"stage3_via_q": self.s3_q_sum / c3.reshape(1, -1, 1, 1, 1),  # to agent i's obs
                "stage3_via_k": self.s3_k_sum / c3.reshape(1, -1, 1, 1, 1),  # to agent j's obs
                "stage3_gap": self.s3_gap_sum / c3.reshape(1, -1, 1, 1),
                "count_stage3": self.s3_count}

    def diagnostics(self, a):
        s3_err = np.abs(a["stage3_via_q"].sum(-1) + a["stage3_via_k"].sum(-1) - a["stage3_gap"]).max()
        return {"stage3_samples_at_baseline_left_out": self.s3_at_baseline,
                "stage3_completeness_max_abs_err_of_mean": float(s3_err),
                "stage3_max_abs_gap_of_mean": float(np.abs(a["stage3_gap"]).max())}


@register_stage
class Deletion(Stage):
    """The deletion check per k in settings.deletion_k: top-k |IG| logits vs k random ones (diagnostics only)."""
    name = "deletion"
    requires = ("stage1",)

    def __init__(self, model, settings):
        super().__init__(model, settings)
        self.deletion: dict = {}

    def add(self, b):
        s1 = b.results["stage1"]
        for k in b.settings.deletion_k:
            if k > s1.logits[0].numel():
                continue
            d = deletion_check(b.trained, s1, b.obs, k=k, n_random=b.settings.deletion_random, seed=b.offset,
                               alive=b.alive.bool())
            z = np.zeros(b.trained.n_agents)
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
        return None

    def arrays(self):
        return {}

    def diagnostics(self, arrays):
        def mean(total, n):  # NaN where nothing was accumulated (none alive, or no random draw possible)
            return np.where(n > 0, total / np.maximum(n, 1), np.nan).tolist()

        dele = {}
        for k, acc in self.deletion.items():
            dele[str(k)] = {"top_k_change": mean(acc["top"], acc["n_top"]),
                            "random_k_change": mean(acc["rand"], acc["n_rand"]),
                            "frac_top_beats_random": mean(acc["beats"], acc["n_rand"]), "count": acc["n"].tolist(),
                            "eligible_logits": acc["eligible"].astype(int).tolist(),
                            "random_pool": np.maximum(acc["eligible"] - k, 0).astype(int).tolist()}
        return {"deletion": dele}


class Aggregate:
    """Every registered stage's accumulator over the batches `add`ed; `arrays()` gives the means."""

    def __init__(self, model: MultiAgentTransformer, settings: StageSettings | None = None,
                 stages: Sequence[str] | None = None):
        self.model, self.settings = model, settings or StageSettings()
        names = list(STAGES) if stages is None else list(stages)
        unknown = [s for s in names if s not in STAGES]
        if unknown:
            raise ValueError(f"stages {unknown} are not registered; registered: {list(STAGES)}")
        for s in names:
            need = [r for r in STAGES[s].requires if r not in names[:names.index(s)]]
            if need:
                raise ValueError(f"stage {s!r} requires {need} to run before it")
        self.stages = {s: STAGES[s](model, self.settings) for s in names}
        self.n_samples = 0

    def add(self, trained, init, obs, baseline, alive, quat_groups=None, timer=None):
        tick = timer or (lambda name: _Null())
        b = Batch(trained, init, obs, baseline, alive.to(torch.float64), self.settings, quat_groups, self.n_samples)
        for name, stage in self.stages.items():
            with tick(name):
                b.results[name] = stage.add(b)
        self.n_samples += obs.shape[0]

    def arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for name, stage in self.stages.items():
            a = stage.arrays()
            if set(a) != set(stage.outputs):
                raise ValueError(f"stage {name!r} returned arrays {sorted(a)} but declares {sorted(stage.outputs)}")
            out.update(a)
        return {k: v.numpy() if isinstance(v, torch.Tensor) else np.asarray(v) for k, v in out.items()}

    def diagnostics(self) -> dict:
        a = self.arrays()
        out = {"samples": self.n_samples}
        for stage in self.stages.values():
            out.update(stage.diagnostics(a))
        return out


class _Null:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


def run_batches(trained, init, obs, baseline, alive, cfg: StageSettings, quat_groups=None, progress=None,
                timer=None, stages: Sequence[str] | None = None) -> Aggregate:
    """Aggregate over samples obs/baseline [M, n, F], alive [M, n], `cfg.batch_size` at a time,
    through the registered stages (or the named ones, in registry order of the names given)."""
    agg = Aggregate(trained, cfg, stages)
    M = obs.shape[0]
    for start in range(0, M, cfg.batch_size):
        sl = slice(start, start + cfg.batch_size)
        agg.add(trained, init, obs[sl], baseline[sl], alive[sl], quat_groups, timer)
        if progress is not None:
            progress.update(min(cfg.batch_size, M - start))
    return agg


def save_npz(path, arrays: dict, meta: dict) -> None:
    np.savez_compressed(path, **arrays, meta=np.array(json.dumps(meta, default=_jsonable)))


def strict_json(meta: dict, **kw) -> str:
    """meta as strict JSON (meta.json): numpy and torch values as Python ones, NaN / inf as null (the
    npz keeps NaN: load_npz gives it back as float('nan'))."""
    from eama.utils.cli import json_safe
    return json.dumps(json_safe(json.loads(json.dumps(meta, default=_jsonable))), allow_nan=False, **kw)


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
