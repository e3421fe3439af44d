"""`python -m eama.bench train scenario=3a2b arch=mat`: training throughput vs simulation alone.

- env_frames_per_s: the same envs in the same TorchRL Collector, random actions (simulation only).
- train_frames_per_s: collection with the real policies + both teams' PPO updates (the training loop).
- ratio = train / env. On 2 cores simulation and learning cannot overlap, so ratio >= 0.5 says
  learning costs no more than simulating.
- MAT autoregressive decoding cost: ms per rollout call (`act`, n decoder passes) vs the
  teacher-forced loss pass (`dist`, one decoder pass) vs the encoder alone, per team.
- Seconds per epoch by part (simulation, the policy's share of collection, advantages, each
  team's PPO update, the rest) and `ratio_bound_free_rollout` = simulate / (simulate + advantages
  + updates): the ratio the loop could reach if rollout inference and overheads cost nothing.
- The policy loss with TorchRL's hard ratio clamp against rl_games' smooth clamp (algo.smooth_clamp):
  ms per forward + backward on one minibatch of the last batch, per team, in the same process.
- Peak resident memory of the process (ru_maxrss); with device=cuda, the device's peak tensor memory
  (torch) and its used memory after the run (Warp's arrays included).
- `physics.backend=warp device=cuda`: the arena stepped by MuJoCo Warp on the learner's GPU.
Defaults are the laptop preset (64 envs x horizon 64, minibatch 1024, 4 mini-epochs).
Last line: one JSON object.
"""
from __future__ import annotations

import json
import resource
import shutil
import tempfile
import time

import torch

from eama.utils.cli import parse_overrides, require, require_device

DEFAULTS = {"scenario": "3a2b", "arch": "mat", "bugs_arch": "", "num_envs": 64, "horizon": 64,
            "minibatch_size": 1024, "mini_epochs": 4, "epochs": 4, "warmup": 1, "threads": 1, "num_workers": 1,
            "device": "cpu", "physics.backend": "c"}


def _timed_batches(collector, n: int, warmup: int, fn=None) -> tuple[float, int]:
    frames, t0, it = 0, None, 0
    for data in collector:
        if fn is not None:
            fn(data)
        it += 1
        if it == warmup:
            t0 = time.perf_counter()
        elif it > warmup:
            frames += data.numel()
        if it >= warmup + n:
            break
    return time.perf_counter() - t0, frames


def _ms(fn, reps: int = 5) -> float:
    sync = torch.cuda.synchronize if torch.cuda.is_initialized() else (lambda: None)  # time the device's work
    fn()
    sync()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    sync()
    return 1e3 * (time.perf_counter() - t0) / reps


def _gpu_memory(device: str) -> dict:
    if not device.startswith("cuda"):
        return {}
    free, total = torch.cuda.mem_get_info(torch.device(device))
    return {"gpu_peak_torch_mb": round(torch.cuda.max_memory_allocated(device) / 2**20, 1),
            "gpu_used_mb": round((total - free) / 2**20, 1)}


def main(overrides: list[str]) -> None:
    from eama.envs import parse_scenario
    from eama.models import ARCHS

    prog = "eama.bench train"
    args = parse_overrides(overrides, DEFAULTS, prog=prog, doc=__doc__.split("\n\n")[0])
    # warmup >= 1: the timer starts after the first batch (start-up); epochs >= 1 timed batches
    require(prog, args, minimum={"num_envs": 1, "horizon": 1, "minibatch_size": 1, "mini_epochs": 1, "epochs": 1,
                                 "warmup": 1, "threads": 1, "num_workers": 1},
            choices={"arch": list(ARCHS), "bugs_arch": ["", *ARCHS], "physics.backend": ["c", "warp"]})
    require_device(prog, args["device"])
    num_ants, num_bugs = parse_scenario(args["scenario"])  # ValueError naming the expected form
    torch.set_num_threads(args["threads"])
    tmp = tempfile.mkdtemp(prefix="eama-bench-")
    try:
        _run(args, tmp, num_ants, num_bugs)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _overrides(args: dict, tmp: str, num_ants: int, num_bugs: int) -> list[str]:
    """The training config of the benchmark: any {m}a{n}b, not only the conf/scenario files."""
    over = [f"scenario.num_ants={num_ants}", f"scenario.num_bugs={num_bugs}", f"arch={args['arch']}",
            f"collector.num_envs={args['num_envs']}",
            f"collector.num_workers={args['num_workers']}", f"algo.horizon={args['horizon']}",
            f"algo.minibatch_size={args['minibatch_size']}", f"algo.mini_epochs={args['mini_epochs']}",
            "logger=csv", "logger.progress_bar=false", "eval.episodes=0", "eval.video=false",
            f"run_dir={tmp}/run", f"train.torch_threads={args['threads']}", f"device={args['device']}"]
    if args["physics.backend"] != "c":
        over.append(f"+env.physics.backend={args['physics.backend']}")
    if args["bugs_arch"]:
        over.append(f"teams.bugs.arch={args['bugs_arch']}")
    return over


def _simulation_rate(exp, stages, args: dict) -> float:
    """Frames per second of the same envs in the same collector class, with random actions."""
    from torchrl.collectors import Collector
    from torchrl.envs.utils import RandomPolicy

    from eama.training.collection import make_env_fn

    env = make_env_fn(exp.cfg, stages, args["num_envs"], 0)()
    col = Collector(env, RandomPolicy(env.full_action_spec), frames_per_batch=exp.cfg.frames_per_batch,
                    total_frames=-1, auto_register_policy_transforms=False,
                    **({} if args["device"] == "cpu" else {"device": args["device"]}))
    t_env, f_env = _timed_batches(col, args["epochs"], args["warmup"])
    col.shutdown()
    return f_env / t_env


def _training_run(exp, stages, args: dict) -> tuple[float, int, list[dict]]:
    """Collection with the real policies + PPO for both teams on every batch: (seconds, frames of
    the timed batches, seconds by part per batch)."""
    from eama.algo.registry import learner_step

    col = exp.make_collector(stages)
    exp.stats.reset(args["num_envs"])
    marks, parts = [time.perf_counter()], []  # per epoch: collection end/learning end, and seconds by part
    last = {}

    def learn(data):
        t_in = time.perf_counter()
        exp.stats(data)
        torch.set_num_threads(exp.cfg.train.update_threads)
        m = learner_step(exp.trainers, data)
        torch.set_num_threads(exp.cfg.train.torch_threads)
        if args["num_workers"] > 1:
            col.update_policy_weights_()
        parts.append({"collect": t_in - marks[-1], "advantages": m["time/advantages_s"],
                      **{f"update_{t}": m[f"time/{t}/update_s"] for t in exp.trainers if f"time/{t}/update_s" in m}})
        marks.append(time.perf_counter())
        last["data"] = data

    t_train, f_train = _timed_batches(col, args["epochs"], args["warmup"], learn)
    col.shutdown()
    return t_train, f_train, parts[args["warmup"]:], last["data"]


def _clamp_costs(exp, data) -> dict:
    """Per learning team: ms of one minibatch's loss forward + backward with the hard and the smooth
    ratio clamp (the same minibatch, the same weights; gradients discarded)."""
    costs = {}
    for team, tr in exp.trainers.items():
        if tr.frozen:
            continue
        k = tr.keys
        flat = data.select(k["obs"], k["action"], k["log_prob"], k["value"], k["advantage"], k["value_target"],
                           k["mask"]).reshape(-1)[:tr.algo.minibatch_size]
        eps, kept = tr.algo.clip_epsilon, tr.loss.smooth_bounds

        def step():
            tr.loss(flat)["loss_objective"].backward()
            tr.optimizer.zero_grad(set_to_none=True)

        entry = {}
        for name, bounds in (("hard_ms", None), ("smooth_ms", (1.0 - eps, 1.0 + eps))):
            tr.loss.smooth_bounds = bounds
            entry[name] = _ms(step)
        tr.loss.smooth_bounds = kept
        entry["smooth_over_hard"] = entry["smooth_ms"] / entry["hard_ms"]
        costs[team] = entry
    return costs


def _epoch_seconds(timed: list[dict], t_train: float, f_train: int, env_fps: float) -> tuple[dict, float]:
    """Where an epoch's time goes (timed epochs only): simulation alone (from the random-action
    run), the policy's share of collection, advantages, each team's update, everything else; and
    the best ratio learning could reach if rollout inference and all overheads were free."""
    epoch = {key: sum(p[key] for p in timed) / len(timed) for key in timed[0]}
    sim = f_train / len(timed) / env_fps  # this epoch's frames at the random-action rate
    update = sum(v for key, v in epoch.items() if key.startswith("update_"))
    epoch_s = {"total": t_train / len(timed), "simulate": sim, "policy_in_collection": epoch["collect"] - sim,
               **{key: v for key, v in epoch.items() if key != "collect"}}
    epoch_s["other"] = epoch_s["total"] - epoch["collect"] - epoch["advantages"] - update
    return epoch_s, sim / (sim + update + epoch["advantages"])


@torch.no_grad()
def _decode_costs(exp, num_envs: int) -> dict:
    """Milliseconds per call of each team's rollout (`act`) and loss (`dist`) passes on a
    rollout-sized batch [num_envs, n, obs]; MAT's encoder alone too."""
    decode = {}
    for team, pol in exp.policies.items():
        model = pol.model
        n, d = pol.model_kwargs["n_agents"], pol.model_kwargs["obs_dim"]
        dev = next(model.parameters()).device
        obs = torch.randn(num_envs, n, d, device=dev)
        act = torch.randn(num_envs, n, pol.model_kwargs["act_dim"], device=dev)
        entry = {"arch": pol.arch, "n_agents": n, "act_ms": _ms(lambda: model.act(obs)),
                 "dist_ms": _ms(lambda: model.dist(obs, act))}
        if pol.arch == "mat":
            entry["encode_ms"] = _ms(lambda: model.encode(obs))
            entry["autoregressive_over_teacher_forced"] = entry["act_ms"] / entry["dist_ms"]
        decode[team] = entry
    return decode


def _run(args: dict, tmp: str, num_ants: int, num_bugs: int) -> None:
    from eama.training.experiment import Experiment

    exp = Experiment.from_overrides(_overrides(args, tmp, num_ants, num_bugs))
    stages = exp.phases[0]["stages"]
    print(f"bench train: {exp.scenario} ants={exp.cfg.teams.ants.arch} bugs={exp.cfg.teams.bugs.arch} "
          f"{args['num_envs']} envs x {args['horizon']} steps, {args['epochs']} timed epochs, "
          f"{args['physics.backend']} physics, learner on {args['device']}")
    env_fps = _simulation_rate(exp, stages, args)
    t_train, f_train, timed, data = _training_run(exp, stages, args)
    train_fps = f_train / t_train
    epoch_s, ratio_bound = _epoch_seconds(timed, t_train, f_train, env_fps)
    decode = _decode_costs(exp, args["num_envs"])
    clamp = _clamp_costs(exp, data)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    result = {"benchmark": "train", "scenario": exp.scenario, "ants_arch": exp.cfg.teams.ants.arch,
              "bugs_arch": exp.cfg.teams.bugs.arch, "num_envs": args["num_envs"], "horizon": args["horizon"],
              "device": args["device"], "backend": args["physics.backend"], **_gpu_memory(args["device"]),
              "num_workers": args["num_workers"], "threads": args["threads"], "epochs": args["epochs"],
              "env_frames_per_s": round(env_fps, 1), "train_frames_per_s": round(train_fps, 1),
              "ratio": round(train_fps / env_fps, 3),
              "epoch_s": {k: round(v, 4) for k, v in epoch_s.items()},
              "ratio_bound_free_rollout": round(ratio_bound, 3), "decode": decode, "clamp": clamp, "peak_rss_mb": round(peak_mb, 1)}
    print(f"env {env_fps:.0f} frames/s, train {train_fps:.0f} frames/s, ratio {train_fps / env_fps:.2f}, "
          f"peak RSS {peak_mb:.0f} MB")
    print("seconds per epoch: " + ", ".join(f"{k} {v:.3f}" for k, v in epoch_s.items())
          + f"; ratio with a free rollout <= {ratio_bound:.2f}")
    print(json.dumps(result))
