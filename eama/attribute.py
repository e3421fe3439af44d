"""`python -m eama.attribute checkpoint=PATH team=ants mode=aggregate episodes=64 keep_every=10 ...`

Three-stage IG attribution of a MAT team from a checkpoint (a file or run folder, read with
eama.checkpoint.load_checkpoint). Rollouts run in the arena the checkpoint was trained in
(its config.scenario.env overrides, e.g. arena__episode_steps). Modes:
  single     one decision step (`step=`) across `episodes` parallel envs (default N = 1024, as the paper)
  case       one episode (env `case_env` of a rollout), six snapshots uniformly over its length
             (render=true draws them with the offscreen MuJoCo renderer, else a schematic)
  aggregate  all timesteps of `episodes` episodes, or every `keep_every`-th, optionally capped at
             `max_samples` rows drawn at random; the subsampling is recorded in the output.
             Defaults are bounded (episodes=64 keep_every=10 max_samples=2048, ~2.5 CPU-minutes);
             `keep_every=1 max_samples=0` takes every timestep.
Writes OUT/attribution_<mode>.npz (arrays + JSON meta), figures (PNG), summary.txt, meta.json.
"""
from __future__ import annotations

import json
import numbers
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch

DEFAULTS = {
    "checkpoint": "", "team": "ants", "mode": "aggregate", "episodes": None, "seed": 0, "steps": 50,
    "rule": "riemann_right", "keep_every": None, "max_steps": 0, "max_samples": None, "step": 100, "case_env": 0,
    "batch_size": 1024, "stage1_chunk": 8192, "stage3_chunk": 512, "stage3": True, "deterministic": True,
    "figures": True, "render": False, "out": "", "dtype": "float32", "threads": 0, "progress": True, "deletion_random": 8,
    "deletion_k": [1, 2, 3],
}

TYPES = {"episodes": int, "keep_every": int, "max_samples": int}
# What an unset (None) `episodes` / `keep_every` / `max_samples` means, per mode. single: the paper's
# N = 1024 envs at one step. aggregate: bounded by default (64 episodes, every 10th step, at most
# 2048 rows drawn at random: ~2.5 CPU-minutes at S = 50); max_samples=0 means no cap.
MODE_DEFAULTS = {"single": {"episodes": 1024, "keep_every": 1, "max_samples": 0},
                 "case": {"episodes": 1, "keep_every": 1, "max_samples": 0},
                 "aggregate": {"episodes": 64, "keep_every": 10, "max_samples": 2048}}


# Integer options: (smallest allowed value, what it means / what the bound is for).
INT_OPTIONS = {
    "episodes": (1, "parallel episodes of the rollout"), "seed": (0, "rollout / subsampling seed"),
    "steps": (1, "IG quadrature steps"), "keep_every": (1, "keep every k-th timestep"),
    "max_steps": (0, "0: until every episode ends"), "max_samples": (0, "0: no cap"),
    "step": (0, "the decision step of single mode"), "case_env": (0, "env index of the case study"),
    "batch_size": (1, "samples per stage call"), "stage1_chunk": (1, "path points per forward"),
    "stage3_chunk": (1, "path points per forward"), "threads": (0, "0: torch's default"),
    "deletion_random": (1, "random draws per deletion check"),
}
BOOL_OPTIONS = ("stage3", "deterministic", "figures", "render", "progress")


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def validate(cfg: dict) -> None:
    """Check every option's type and range (SystemExit naming the option, the value and what is
    expected), so a bad value stops before any rollout or attribution work."""
    for key, (lo, what) in INT_OPTIONS.items():
        v = cfg[key]
        if not _is_int(v) or v < lo:
            raise SystemExit(f"{key} must be an integer >= {lo} ({what}), got {v!r}")
        cfg[key] = int(v)
    ks = cfg["deletion_k"]
    if not isinstance(ks, (list, tuple)) or not all(_is_int(k) and k >= 1 for k in ks):
        raise SystemExit(f"deletion_k must be a list of integers >= 1 (logits replaced by the deletion check; "
                         f"empty: no check), got {ks!r}")
    cfg["deletion_k"] = [int(k) for k in ks]
    for key in BOOL_OPTIONS:
        if not isinstance(cfg[key], bool):
            raise SystemExit(f"{key} must be true or false, got {cfg[key]!r}")
    from eama.attribution.quadrature import RULES
    if cfg["rule"] not in RULES:
        raise SystemExit(f"rule must be one of {', '.join(RULES)}, got {cfg['rule']!r}")
    if cfg["rule"] == "trapezoid" and cfg["steps"] < 2:
        raise SystemExit(f"steps must be an integer >= 2 with rule=trapezoid, got {cfg['steps']!r}")
    if cfg["dtype"] not in ("float32", "float64"):
        raise SystemExit(f"dtype must be float32 or float64, got {cfg['dtype']!r}")
    for key in ("checkpoint", "team", "out"):
        if not isinstance(cfg[key], (str, Path)):
            raise SystemExit(f"{key} must be a string, got {cfg[key]!r}")


def resolve(cfg: dict) -> dict:
    """DEFAULTS, then `cfg`, then the mode's defaults for the keys left unset (None); every option
    is then checked (`validate`)."""
    cfg = {**DEFAULTS, **cfg}
    if cfg["mode"] not in MODE_DEFAULTS:
        raise SystemExit(f"unknown mode {cfg['mode']!r}; expected single, case or aggregate")
    used = []
    for k, v in MODE_DEFAULTS[cfg["mode"]].items():
        if cfg[k] is None:
            cfg[k] = v
            used.append(k)
    cfg["mode_defaults_used"] = used  # stated in the output
    validate(cfg)
    return cfg


def _timer(times: dict):
    @contextmanager
    def tick(name):
        t0 = time.perf_counter()
        yield
        times[name] = times.get(name, 0.0) + time.perf_counter() - t0
    return tick


def _settings(cfg):
    from eama.attribution.runner import StageSettings
    return StageSettings(steps=cfg["steps"], rule=cfg["rule"], stage1_chunk=cfg["stage1_chunk"],
                         stage3_chunk=cfg["stage3_chunk"], batch_size=cfg["batch_size"], stage3=cfg["stage3"],
                         deletion_random=cfg["deletion_random"], deletion_k=tuple(cfg["deletion_k"]))


def snapshot_info(obs_agent0: torch.Tensor, num_ants: int, num_bugs: int, team: str, title: str = "") -> dict:
    """Positions of every agent and the arena radius read from one agent-0 observation (layout sources)."""
    from eama.envs import observation_layout
    pos: dict[str, list[float]] = {}
    radius = 1.0
    for e in observation_layout(num_ants, num_bugs, team, 0):
        if e.source[0] == "pos" and e.source[2] in (0, 1):
            pos.setdefault(e.agent, [0.0, 0.0])[e.source[2]] = float(obs_agent0[e.index])
        elif e.source[0] == "radius":
            radius = float(obs_agent0[e.index])
    palette = ["tab:blue", "tab:green", "tab:purple", "tab:cyan", "tab:olive"]
    colors = {name: (palette[int(name[3:]) % 5] if name.startswith("Ant") else ("tab:red", "tab:orange", "tab:brown")[
        int(name[3:]) % 3]) for name in pos}
    return {"positions": {k: tuple(v) for k, v in pos.items()}, "radius": radius, "colors": colors, "title": title}


def _labels(ckpt, team, model):
    from eama.attribution.layout import obs_labels
    return [obs_labels(ckpt["num_ants"], ckpt["num_bugs"], team, a, model.obs_dim) for a in range(model.n_agents)]


def _samples(cfg, ckpt, rng):
    """(obs, baseline, alive, description, extra) for the mode, from env rollouts."""
    from eama.attribution.rollout import collect
    from eama.checkpoint import env_overrides
    mode, team = cfg["mode"], cfg["team"]
    env = env_overrides(ckpt)  # the arena the checkpoint was trained in
    if mode == "single":
        t = cfg["step"]
        ro = collect(ckpt, team, cfg["episodes"], seed=cfg["seed"], max_steps=t + 1, keep_every=max(t, 1),
                     deterministic=cfg["deterministic"], progress=cfg["progress"], **env)
        row = int((ro.steps == t).nonzero()[0]) if (ro.steps == t).any() else None
        if row is None:
            raise SystemExit(f"step {t} was not reached: every episode ended before it (longest "
                             f"{int(ro.lengths.max())} steps in this arena, overrides {env or 'none'}); "
                             "choose a smaller step=")
        ok = ro.valid[row]
        if not ok.any():
            raise SystemExit(f"every episode ended before step {t}; choose a smaller step=")
        desc = (f"single decision step t={t} across {int(ok.sum())} of {cfg['episodes']} envs (others had ended)"
                + (" [default N=1024]" if "episodes" in cfg["mode_defaults_used"] else ""))
        return ro.obs[row][ok], ro.start_obs[ok], ro.alive[row][ok], desc, {"steps": [t], "_keep_obs": True}
    if mode == "case":
        n_env = max(cfg["case_env"] + 1, 1)
        e = cfg["case_env"]
        ro = collect(ckpt, team, n_env, seed=cfg["seed"], max_steps=cfg["max_steps"] or None, keep_every=1,
                     deterministic=cfg["deterministic"], progress=cfg["progress"], record_env=e, **env)
        from eama.envs.render import strip_indices
        length = int(ro.lengths[e])
        snaps = strip_indices(length, min(6, length))
        desc = f"case study: env {e} of seed {cfg['seed']}, episode length {length}, snapshots at steps {snaps}"
        idx = torch.tensor(snaps)
        extra = {"steps": snaps, "length": length, "rendered": False}
        if cfg["render"] and cfg["figures"]:
            from eama.attribution.rollout import render_states
            try:
                extra["_frames"] = render_states(ckpt["scenario"], ro.states[idx], snaps, **env)
                extra["rendered"] = True
            except Exception as err:  # no GL context here: fall back to the schematic, say why
                extra["render_error"] = f"{type(err).__name__}: {err}"
                print(f"rendering failed ({extra['render_error']}); drawing schematics instead", file=sys.stderr)
        return (ro.obs[idx, e], ro.start_obs[e].expand(len(snaps), -1, -1), ro.alive[idx, e], desc, extra)
    if mode == "aggregate":
        ro = collect(ckpt, team, cfg["episodes"], seed=cfg["seed"], max_steps=cfg["max_steps"] or None,
                     keep_every=cfg["keep_every"], deterministic=cfg["deterministic"], progress=cfg["progress"], **env)
        obs, base, alive, steps, _ = ro.flat()
        total = obs.shape[0]
        desc = (f"aggregate over {cfg['episodes']} episodes (lengths {int(ro.lengths.min())}-{int(ro.lengths.max())}), "
                f"every {cfg['keep_every']}-th timestep: {total} (episode, timestep) rows")
        if cfg["max_samples"] and total > cfg["max_samples"]:
            pick = torch.from_numpy(rng.choice(total, cfg["max_samples"], replace=False)).sort().values
            obs, base, alive = obs[pick], base[pick], alive[pick]
            desc += f", of which {cfg['max_samples']} drawn uniformly at random (seed {cfg['seed']})"
            steps = steps[pick]
        if cfg["mode_defaults_used"]:
            desc += " [bounded aggregate defaults: " + ", ".join(
                f"{k}={cfg[k]}" for k in cfg["mode_defaults_used"]) + "; set them to change]"
        at0 = int((steps == 0).sum())
        if cfg["stage3"]:
            desc += (f"; {at0} of them at t=0, where the observation is the Stage-3 baseline, are left out of "
                     "the Stage-3 means (their Stage-3 attribution is exactly zero)")
        return obs, base, alive, desc, {"episode_lengths": ro.lengths.tolist()}
    raise SystemExit(f"unknown mode {mode!r}; expected single, case or aggregate")


def run(cfg: dict, samples=None):
    """Run attribution per `cfg` (DEFAULTS keys). `samples` = (obs, baseline, alive, description,
    extra) bypasses the environment. Returns (arrays, meta, out_dir)."""
    from eama.attribution.layout import agent_names, quat_groups
    from eama.attribution.runner import Aggregate, run_batches, save_npz
    from eama.checkpoint import env_overrides, load_checkpoint, mat_from_checkpoint

    cfg = resolve(cfg)
    if not cfg["checkpoint"]:
        raise SystemExit("checkpoint=PATH is required (an eama-checkpoint-v1 file or a run folder)")
    if cfg["threads"]:
        torch.set_num_threads(cfg["threads"])
    ckpt = load_checkpoint(cfg["checkpoint"], teams=[cfg["team"]])  # CheckpointError if missing/corrupt
    trained, init = mat_from_checkpoint(ckpt, cfg["team"])
    out = Path(cfg["out"] or f"attribution_out/{Path(cfg['checkpoint']).stem}_{cfg['team']}_{cfg['mode']}")
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(cfg["seed"])
    t0 = time.perf_counter()
    obs, base, alive, desc, extra = samples if samples is not None else _samples(cfg, ckpt, rng)
    frames = extra.pop("_frames", None)
    keep_obs = extra.pop("_keep_obs", False)
    t_roll = time.perf_counter() - t0
    groups = quat_groups(ckpt["num_ants"], ckpt["num_bugs"], cfg["team"], trained.obs_dim)
    st = _settings(cfg)
    times: dict[str, float] = {}
    bar = None
    if cfg["progress"]:
        from tqdm.auto import tqdm
        bar = tqdm(total=obs.shape[0], desc="attribution", unit="sample")
    dtype = getattr(torch, cfg["dtype"])
    trained, init = trained.to(dtype), init.to(dtype)  # float64: completeness checks below float32 rounding
    obs, base = obs.to(dtype), base.to(dtype)
    if cfg["mode"] == "case":  # per snapshot, no averaging across snapshots
        per = []
        for s in range(obs.shape[0]):
            agg = Aggregate(trained)
            agg.add(trained, init, obs[s:s + 1], base[s:s + 1], alive[s:s + 1], st, groups, _timer(times))
            per.append((agg.arrays(), agg.diagnostics()))
            if bar is not None:
                bar.update(1)
        arrays = {k: np.stack([p[0][k] for p in per]) for k in per[0][0]}
        diag = {"per_snapshot": [p[1] for p in per]}
        arrays["snapshot_obs"] = obs.numpy()
    else:
        agg = run_batches(trained, init, obs, base, alive, st, groups, progress=bar, timer=_timer(times))
        arrays, diag = agg.arrays(), agg.diagnostics()
        if keep_obs:  # single mode: the attributed observations (one step of N envs) beside the results
            arrays["sample_obs"] = obs.numpy()
    if bar is not None:
        bar.close()
    agents = agent_names(cfg["team"], trained.n_agents)
    meta = {"config": cfg, "checkpoint_path": ckpt["_path"], "env_overrides": env_overrides(ckpt),
            "scenario": ckpt["scenario"], "num_ants": ckpt["num_ants"], "num_bugs": ckpt["num_bugs"],
            "agents": agents, "samples": int(obs.shape[0]), "subsampling": desc, **extra, "quat_groups": groups,
            "seconds": {"rollout": t_roll, **times}, "diagnostics": diag,
            "index_convention": "arrays 0-based [.., h, i(query), j(key), ..]; labels w_ij 1-based as in the paper",
            "stage3_terms": "stage3_via_q[h,i,j,d,f]: to obs feature f of agent i (query, through q_i); "
                            "stage3_via_k: to obs feature f of agent j (key, through k_j)"}
    save_npz(out / f"attribution_{cfg['mode']}.npz", arrays, meta)
    (out / "meta.json").write_text(json.dumps(meta, indent=1, default=str))
    labels = _labels(ckpt, cfg["team"], trained)
    (out / "summary.txt").write_text(summary_text(arrays, meta, labels))
    if cfg["figures"]:
        write_figures(arrays, meta, out, labels, obs=obs, frames=frames)
    return arrays, meta, out


def summary_text(arrays, meta, labels) -> str:
    """The paper-style summary (per snapshot in case mode) plus the deletion check."""
    from eama.attribution.summary import summarize
    agents = meta["agents"]
    if meta["config"]["mode"] != "case":
        text = summarize(arrays, agents, labels)
        dele = meta["diagnostics"].get("deletion", {})
    else:
        steps = meta["steps"]
        text = "\n\n".join(f"snapshot {s + 1} (t={steps[s]}):\n" + summarize(
            {k: v[s] for k, v in arrays.items() if k != "snapshot_obs"}, agents, labels) for s in range(len(steps)))
        dele = {}
    if dele:
        text += ("\ndeletion check: top-k and random-k logits both among those that can affect the agent's action "
                 "(decoding is causal: rows i <= a with one encoder block), random ones excluding the top-k; nan: fewer "
                 "than k such logits outside the top-k")
    for k, d in dele.items():
        text += (f"\ndeletion check k={k}: action change (L2) top-k logits -> baseline "
                 f"{np.round(d['top_k_change'], 4).tolist()} vs k random {np.round(d['random_k_change'], 4).tolist()} "
                 f"(fraction of draws top > random {np.round(d['frac_top_beats_random'], 3).tolist()}; "
                 f"eligible logits {d.get('eligible_logits', '?')})")
    return f"{meta['subsampling']}\n\n{text}\n"


def write_figures(arrays, meta, out: Path, labels, obs=None, frames=None):
    import matplotlib.pyplot as plt

    from eama.attribution import figures as F
    from eama.attribution.summary import stage3_map, top_logits
    agents, n = meta["agents"], len(meta["agents"])
    if meta["config"]["mode"] != "case":
        F.stage1_figure(arrays["stage1"], agents).savefig(out / "stage1.png", dpi=120)
        F.stage2_figure(arrays["stage2"]).savefig(out / "stage2.png", dpi=120)
        F.stage2_figure(arrays["stage2_abs"], absolute=True).savefig(out / "stage2_abs.png", dpi=120)
        if meta["config"]["stage3"]:
            for a in range(n):
                _, i, j, _ = top_logits(arrays["stage1"], a, 1)[0]
                pairs = [(a, a)] + ([(i, j)] if (i, j) != (a, a) else [])
                F.stage3_figure(arrays["stage3_via_q"], arrays["stage3_via_k"], pairs, labels, agents).savefig(
                    out / f"stage3_{agents[a]}.png", dpi=160)
    else:
        steps = meta["steps"]
        try:
            snaps = [snapshot_info(obs[s, 0], meta["num_ants"], meta["num_bugs"], meta["config"]["team"],
                                   f"t={steps[s]}") for s in range(len(steps))]
        except ImportError:
            snaps = [{"positions": {}, "radius": 1.0, "colors": {}, "title": f"t={steps[s]}"} for s in range(len(steps))]
        A = arrays["stage1"].shape[2]
        h = arrays["stage2"].shape[1]
        for a in range(n):
            m1 = [arrays["stage1"][s, a].reshape(A, -1) for s in range(len(steps))]
            F.case_figure(snaps, m1, f"Stage 1, {agents[a]}: action dims x w_ij", xlabels=F.w_labels(n, h),
                          ylabels=[f"a{d}" for d in range(A)], images=frames).savefig(out / f"case_stage1_{agents[a]}.png", dpi=110)
            m2 = [arrays["stage2"][s, :, a].reshape(-1, arrays["stage2"].shape[-1]) for s in range(len(steps))]
            F.case_figure(snaps, m2, f"Stage 2, {agents[a]}: w_{a + 1}j rows x feature dims",
                          ylabels=[f"w{a + 1}{j + 1}" for j in range(n)] * h, images=frames).savefig(
                out / f"case_stage2_{agents[a]}.png", dpi=110)
            if meta["config"]["stage3"]:
                m3 = [stage3_map(arrays["stage3_via_q"][s], arrays["stage3_via_k"][s], 0, a, a) for s in range(len(steps))]
                F.case_figure(snaps, m3, f"Stage 3, {agents[a]}: c_{a + 1}{a + 1} dims x obs^{a + 1} (q- and k-terms)",
                              images=frames).savefig(out / f"case_stage3_{agents[a]}.png", dpi=110)
    plt.close("all")


def main(argv: list[str] | None = None) -> None:
    from eama.bench import parse_overrides
    from eama.checkpoint import CheckpointError
    cfg = parse_overrides(list(sys.argv[1:] if argv is None else argv), DEFAULTS, TYPES, prog="eama.attribute")
    try:
        arrays, meta, out = run(cfg)
    except CheckpointError as err:
        raise SystemExit(f"eama.attribute: {err}") from None
    print((out / "summary.txt").read_text())
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
