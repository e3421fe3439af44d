"""`Experiment`: one training run of both teams (BenchMARL-style, importable).

Reads top to bottom in TorchRL script order: config -> env -> modules -> collector -> loss ->
loop -> evaluation, each a named setup step. Both teams act in the same batched env (one
TensorDictSequential policy), and each team has its own learner on the same collected batch
(`algo.name`, eama/algo/registry.py; PPO, eama.algo.ppo, is the one built in).

    from eama.training.experiment import Experiment
    exp = Experiment.from_overrides(["experiment=smoke", "scenario=3a2b", "arch=mlp"], callbacks=[...])
    summary = exp.run()

What the loop does not own lives beside it: the run folder and what may resume it
(eama.storage.run_folder), metrics.csv and wandb (eama.storage.metrics_log), the episode statistics of collected
batches (eama.training.episode_stats), curves.png (eama.training.curves), and added behaviour (eama.training.callbacks: the
progress bar and the periodic JSON line are callbacks too).

The curriculum is a list of phases (Config.phases()): each phase builds the env with its per-team
rewards and continues from the previous phase's weights (stage 2 starts from the stage-1
checkpoint, which is also written to checkpoints/stage1.pt).
"""
from __future__ import annotations

import copy
import os
import sys
import time
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import TensorDictSequential

from eama.algo.registry import learner_state, learner_step, make_learner
from eama.models import TeamPolicy, make_team_policy
from eama.schema.compose import compose_config
from eama.schema.config import TEAMS, Config, from_dict
from eama.storage.checkpoint import (
    FORMAT,
    CheckpointError,
    check_arena,
    load_checkpoint,
    load_team_weights,
    rng_state,
    save_checkpoint,
    seed_rngs,
    set_rng_state,
)
from eama.storage.metrics_log import MetricsLog
from eama.storage.run_folder import (
    check_resume_overrides,
    load_resumable,
    make_run_dir,
    phase_results_from_metrics,
    planned_run_dir,
    read_summary,
    run_summary,
    write_summary,
)
from eama.training import carry
from eama.training.callbacks import Callback, Callbacks, PrintMetrics, ProgressBar
from eama.training.collection import arena_overrides, make_collector, make_env_fn
from eama.training.curves import plot_curves
from eama.training.episode_stats import EpisodeStats
from eama.training.guards import TrainingError, check_batch_memory, check_finite_weights, check_physics
from eama.utils import faults


class Experiment:
    """One training run of both teams: `Experiment(cfg, callbacks=[...]).run()`.

    Setup happens in named steps, in order, and everything that can fail is checked before the
    run folder exists: _setup_config (resume, init_from checkpoints, run folder name), _setup_env
    (sizes from a 1-world env), _setup_policies (both team models, init_from weights), _setup_trainers
    (a learner per team; a resume restores them), _setup_run_folder."""

    def __init__(self, cfg: Config, callbacks: list[Callback] | tuple = ()) -> None:
        self._setup_config(cfg)
        env = make_env_fn(self.cfg, self.phases[0]["stages"], 1, self.cfg.seed)()  # phase 0's; only its specs are used
        try:
            self._setup_env(env)
            self._setup_policies(env)
        finally:
            env.close()
        self._setup_trainers()
        self._setup_run_folder()
        built_in = [ProgressBar()] if self.cfg.logger.progress_bar else []
        built_in += [PrintMetrics(self.cfg.logger.print_every)] if self.cfg.logger.print_every else []
        self.callbacks = Callbacks([*built_in, *callbacks])
        self.phase: dict | None = None  # the phase being trained
        self._stop_reason: str | None = None
        self._stop_signal: int | None = None  # the signal that asked for the stop (eama/utils/signals.py)

    @classmethod
    def from_overrides(cls, overrides: list[str] | None = None, callbacks: list[Callback] | tuple = ()) -> "Experiment":
        check_resume_overrides(overrides or [])
        return cls(compose_config(overrides), callbacks=callbacks)

    # ------------------------------------------------------------------ setup steps
    def _setup_config(self, cfg: Config) -> None:
        self.resume_ckpt = None
        if cfg.resume:
            self.resume_ckpt = load_resumable(cfg.resume)
            resume_path = cfg.resume
            cfg = from_dict(self.resume_ckpt["config"], f"checkpoint {self.resume_ckpt['_path']!r}")
            cfg.resume = resume_path
        self.cfg = cfg.validate()
        check_batch_memory(cfg)  # before anything big is built
        self.phases = cfg.phases()
        self.total_epochs = sum(p["epochs"] for p in self.phases)
        self.scenario = cfg.scenario.label
        self.init_ckpts = {}
        for team in TEAMS:
            src = cfg.team(team).init_from
            if src and self.resume_ckpt is None:
                ck = load_checkpoint(src, scenario=self.scenario, teams=[team])
                check_arena(ck, cfg.profile, cfg.arena_revision, f"teams.{team}.init_from")
                if ck["teams"][team]["arch"] != cfg.team(team).arch:
                    raise CheckpointError(f"teams.{team}.init_from={src!r} holds a {ck['teams'][team]['arch']!r} "
                                          f"model but teams.{team}.arch={cfg.team(team).arch!r}")
                self.init_ckpts[team] = ck
        planned_run_dir(cfg, self.resume_ckpt)  # an explicit run_dir that is taken fails here, before any work
        if os.environ.get("EAMA_FAULT"):
            faults.parse(os.environ["EAMA_FAULT"])  # a malformed test hook fails here, before any work
        torch.set_num_threads(cfg.train.torch_threads)
        seed_rngs(cfg.seed)

    def _setup_env(self, env) -> None:
        self.team_sizes = dict(env.team_sizes)
        self.episode_steps = env.cfg.arena.episode_steps

    def _setup_policies(self, env) -> None:
        """Both team models sized from the env's specs; init_from weights are loaded and checked here."""
        self.policies: dict[str, TeamPolicy] = {}
        self.init_states: dict[str, dict] = {}  # each model's initialisation (the attribution baseline)
        for team in TEAMS:
            tc = self.cfg.team(team)
            pol = make_team_policy(tc.arch, team, env, **tc.model_kwargs())
            self.init_states[team] = copy.deepcopy(pol.model.state_dict())
            if team in self.init_ckpts:
                entry = self.init_ckpts[team]["teams"][team]
                load_team_weights(pol, entry, team, source=self.init_ckpts[team]["_path"])
                # Keep the original initialisation (the attribution baseline) of the loaded lineage.
                self.init_states[team] = entry["init_model_state"]
            pol.model.to(self.cfg.device)  # the learner's device: the collector's batches stay there
            self.policies[team] = pol
        self.policy = TensorDictSequential(*(self.policies[t].actor for t in TEAMS))

    def _setup_trainers(self) -> None:
        cfg = self.cfg
        # one learner per team, the one algo.name registers (eama/algo/registry.py: its contract)
        self.trainers = {t: make_learner(cfg.algo.name, self.policies[t], cfg.algo, lr=cfg.team(t).lr,
                                         frozen=cfg.team(t).frozen) for t in TEAMS}
        self.counters = {"epoch": 0, "frames": 0, "phase_index": 0, "phase_epoch": 0, "episodes": 0,
                         "wall_time_s": 0.0}
        self.stats = EpisodeStats(self.team_sizes, cfg.profile)
        self._carry = None  # the episodes in flight at the last batch's end (eama/training/carry.py)
        # a record per finished phase ({name, stages, eval}), added once its evaluation is logged; checkpointed for summary.json
        self.phase_results: list[dict] | None = []
        if self.resume_ckpt is not None:
            self._restore(self.resume_ckpt)

    def _setup_run_folder(self) -> None:
        # only now, with everything built and checked; the writer lock is held until `close`
        self.run_dir, self._writer_lock = make_run_dir(self.cfg, self.resume_ckpt)
        self.metrics_log = MetricsLog(self.run_dir, self.cfg, self.counters)

    def _restore(self, ck: dict) -> None:
        for team in TEAMS:
            entry = ck["teams"][team]
            load_team_weights(self.policies[team], entry, team)
            self.init_states[team] = entry["init_model_state"]
            self.trainers[team].load_state_dict(entry)
        counters = dict(ck["counters"])
        self.stats.recent.clear()
        self.stats.recent.extend(counters.pop("recent_outcomes", []))
        self.counters.update(counters)
        set_rng_state(ck["rng"])
        self._carry = ck.get("carry")  # none in checkpoints from before: the resume starts new episodes
        # None: a checkpoint from before phase records; rebuilt from metrics.csv once the folder is known
        self.phase_results = [dict(r) for r in ck["phase_results"]] if "phase_results" in ck else None
        print(f"eama: resuming {ck['_path']} at epoch {self.counters['epoch']} "
              f"(phase {self.counters['phase_index']}, frames {self.counters['frames']}); "
              "the configuration comes from the checkpoint", file=sys.stderr)

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self) -> dict:
        teams = {}
        for t in TEAMS:
            pol, tr = self.policies[t], self.trainers[t]
            teams[t] = {"arch": pol.arch, "model_kwargs": dict(pol.model_kwargs), "model_state": pol.model.state_dict(),
                        "init_model_state": self.init_states[t], **learner_state(tr), "frozen": tr.frozen,
                        "stage": self.phase["stages"].get(t) if self.phase else None}
        return {"format": FORMAT, "scenario": self.scenario, "num_ants": self.team_sizes["ants"], "num_bugs": self.team_sizes["bugs"],
                "config": self.cfg.to_dict(), "teams": teams, "counters": {**self.counters, "recent_outcomes": list(self.stats.recent)},
                "rng": rng_state(), "run_dir": str(self.run_dir), "phases": self.phases,
                "phase_results": list(self.phase_results or []), "carry": carry.current(self._carry, self.counters)}

    def save(self, name: str = "last") -> Path:
        path = save_checkpoint(self.checkpoint(), self.run_dir / "checkpoints" / f"{name}.pt")
        self._saved_epoch = self.counters["epoch"]
        return path

    # ------------------------------------------------------------------ collector
    def make_collector(self, stages: dict[str, str]):
        # new episodes at every phase start (the seed moves with the epoch); a resume puts its own back (carry.restore)
        return make_collector(self.cfg, self.policy, stages, seed=self.cfg.seed + 7919 * (self.counters["epoch"] + 1))

    def log(self, metrics: dict[str, Any], phase: str) -> None:
        self.metrics_log.log(metrics, phase)

    def request_stop(self, reason: str, signum: int | None = None) -> None:
        """End the run cleanly after the current epoch (a callback's early stop, or SIGTERM / SIGUSR1:
        eama/utils/signals.py): last.pt is written, summary.json is not, and `resume=` continues the run later."""
        self._stop_reason = str(reason)
        self._stop_signal = signum if signum is not None else self._stop_signal

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, stages: dict[str, str], episodes: int | None = None) -> dict[str, Any]:
        """Deterministic episodes of the current policies on the phase's rewards (eval/* metrics)."""
        from eama.evaluation.play import evaluation_metrics

        env = make_env_fn(self.cfg, stages, self.cfg.eval.num_envs, self.cfg.seed + 99991)()
        label = f"evaluation ({', '.join(sorted(set(stages.values())))})" if self.cfg.logger.progress_bar else None
        try:
            return evaluation_metrics(env, self.policy, self.cfg.eval.episodes if episodes is None else episodes,
                                      formation=self.cfg.eval.formation, progress=label)
        finally:
            env.close()

    # ------------------------------------------------------------------ loop
    def run(self) -> dict[str, Any]:
        """Train every phase not yet done, evaluating at each phase end; write curves, video and
        summary.json. A resumed run first redoes a phase-end evaluation a kill interrupted, and a
        resumed finished run leaves a complete summary.json as it is. The run folder's writer lock
        is released at the end, however the run ends."""
        try:
            return self._run()
        finally:
            self.close()

    def close(self) -> None:
        """Release the run folder's writer lock (another process may then resume the run)."""
        lock = getattr(self, "_writer_lock", None)
        if lock is not None:
            lock.release()

    def _run(self) -> dict[str, Any]:
        c = self.counters
        if self.phase_results is None:
            self.phase_results = phase_results_from_metrics(self.run_dir, self.phases, c, self.cfg.eval.episodes)
        if self._finished():
            done = read_summary(self.run_dir, self.phases)
            if done is not None:
                print(f"eama: {self.run_dir} has finished; summary.json is complete and left as it is", file=sys.stderr)
                return done
            return self._finish_run()  # killed after its last checkpoint: curves, video, summary
        pending = self._pending_phase()
        self.metrics_log.open(resumed_epoch=c["epoch"] if self.resume_ckpt is not None else None,
                              pending_eval=pending["name"] if pending else None)
        from eama.storage.provenance import record_session  # the code of this (re)start

        record_session(self.run_dir, c)
        from eama.utils.signals import stop_on_signals

        with stop_on_signals(self.request_stop):  # SIGTERM / SIGUSR1: stop after this epoch, last.pt written
            try:
                self.callbacks.on_setup(self)
                if pending is not None:  # killed during its evaluation: the checkpoint holds that phase's end
                    print(f"eama: redoing the evaluation after {pending['name']} that the kill interrupted", file=sys.stderr)
                    self._end_phase(self.phases.index(pending))
                for pi in range(c["phase_index"], len(self.phases)):
                    phase = self.phase = self.phases[pi]
                    if self._stop_reason is not None:  # asked during setup or the last phase-end evaluation
                        return self._stopped()
                    if pi > 0 and c["phase_epoch"] == 0 and self.cfg.curriculum.reset_optimizer:
                        for team, tr in self.trainers.items():
                            # only a team whose reward changes starts afresh; frozen teams are left untouched
                            if not tr.frozen and phase["stages"][team] != self.phases[pi - 1]["stages"][team]:
                                tr.reset_optimizer()
                    if c["phase_epoch"] < phase["epochs"]:
                        self.callbacks.on_phase_start(self, phase)
                        self._run_phase(phase)
                    if self._stop_reason is not None:
                        return self._stopped()
                    c["phase_index"], c["phase_epoch"] = pi + 1, 0
                    self.save(phase["name"])  # the phase's training is safe before its evaluation starts
                    self.save("last")
                    self._end_phase(pi)
            finally:
                self.callbacks.on_close(self)
                self.metrics_log.close()
        faults.point("summary", c["epoch"])
        return self._finish_run()

    def _stopped(self) -> dict[str, Any]:
        """End a run asked to stop (request_stop): last.pt written, no summary.json."""
        c = self.counters
        self.save("last")
        print(f"eama: stopped at epoch {c['epoch']}: {self._stop_reason}; resume={self.run_dir} continues it",
              file=sys.stderr)
        return {"run_dir": str(self.run_dir), "stopped": self._stop_reason, "signal": self._stop_signal,
                "counters": dict(c), "checkpoint": str(self.run_dir / "checkpoints" / "last.pt"), "phases": []}

    def _run_phase(self, phase: dict) -> None:
        cfg, c = self.cfg, self.counters
        collector = self.make_collector(phase["stages"])
        self.stats.reset(cfg.collector.num_envs, new_stage=c["phase_epoch"] == 0)  # a resumed stage keeps its window
        try:
            carry.restore(collector, self.stats, self._carry, c)  # a resume: the same episodes go on
            t0, p0 = time.perf_counter(), time.process_time()
            for data in collector:
                t_collect = time.perf_counter() - t0
                if data.ndim != 2:  # [num_envs, horizon]
                    data = data.reshape(cfg.collector.num_envs, -1)
                metrics = self.stats(data)
                c["episodes"] += int(metrics["collection/episodes_finished"])
                check_physics(metrics["collection/physics_resets"], data.numel(), cfg, c["epoch"] + 1)
                self.callbacks.on_batch_collected(self, data, metrics)
                t1 = time.perf_counter()
                faults.set_epoch(c["epoch"] + 1)
                torch.set_num_threads(cfg.train.update_threads)  # the simulation threads idle meanwhile
                metrics.update(learner_step(self.trainers, data))
                torch.set_num_threads(cfg.train.torch_threads)
                check_finite_weights(self.policies, self.trainers, c["epoch"] + 1, getattr(self, "_saved_epoch", None))
                if cfg.collector.num_workers > 1:
                    collector.update_policy_weights_()
                t_train = time.perf_counter() - t1
                frames = data.numel()
                c["epoch"] += 1
                c["phase_epoch"] += 1
                c["frames"] += frames
                c["wall_time_s"] += t_collect + t_train
                metrics.update({"time/collect_s": t_collect, "time/train_s": t_train,
                                "time/frames_per_s": frames / max(t_collect + t_train, 1e-9),
                                "time/env_frames_per_s": frames / max(t_collect, 1e-9)})
                if cfg.collector.num_workers == 1:  # all simulation in this process: its CPU time is the run's
                    metrics["time/cpu_s"] = time.process_time() - p0
                self.callbacks.on_batch_end(self, data, metrics)
                self.log(metrics, phase["name"])
                # (not at the phase's last epoch: the phase-end evaluation follows, the same episodes)
                if (cfg.eval.every and c["epoch"] % cfg.eval.every == 0 and cfg.eval.episodes > 0
                        and c["phase_epoch"] < phase["epochs"]):
                    ev = self.evaluate(phase["stages"])
                    self.callbacks.on_evaluation_end(self, phase, ev)
                    self.log(ev, phase["name"])
                self._carry = carry.capture(collector, self.stats, c, phase["epochs"])
                if c["phase_epoch"] >= phase["epochs"] or self._stop_reason is not None:
                    break
                if cfg.train.checkpoint_every and c["epoch"] % cfg.train.checkpoint_every == 0:
                    self.save("last")
                t0, p0 = time.perf_counter(), time.process_time()
        finally:
            collector.shutdown()

    def _end_phase(self, pi: int) -> None:
        """Phase-end evaluation of phase `pi` (its checkpoint is written), logged, then recorded in
        the phase and last checkpoints: a kill before that record makes a resume redo it."""
        phase = self.phase = self.phases[pi]
        info: dict[str, Any] = {"name": phase["name"], "stages": phase["stages"]}
        if self.cfg.eval.episodes > 0:
            ev = self.evaluate(phase["stages"])
            faults.point("stage_eval", self.counters["epoch"])
            self.callbacks.on_evaluation_end(self, phase, ev)
            self.log(ev, phase["name"])
            info["eval"] = ev
        self.phase_results.append(info)
        self.save(phase["name"])
        self.save("last")
        self.callbacks.on_phase_end(self, info)

    def _pending_phase(self) -> dict | None:
        """The finished phase whose end-of-phase evaluation a kill interrupted (None: none)."""
        done = {r["name"] for r in self.phase_results or []}
        pi = self.counters["phase_index"] - 1
        if 0 <= pi < len(self.phases) and self.phases[pi]["name"] not in done:
            return self.phases[pi]
        return None

    def _finished(self) -> bool:
        return (self.counters["phase_index"] >= len(self.phases)
                and [r["name"] for r in self.phase_results] == [p["name"] for p in self.phases])

    def _finish_run(self) -> dict[str, Any]:
        cfg = self.cfg
        summary = run_summary(self.run_dir, self.phase_results, self.counters, cfg.logger.csv)
        summary["curves"] = plot_curves(self.run_dir) if cfg.logger.csv else None
        if cfg.eval.video:
            from eama.evaluation.play import render_episode

            summary["video"] = render_episode(self.scenario, self.policy, str(self.run_dir), cfg.seed,
                                              {**arena_overrides(cfg), "device": cfg.device})
        from eama.storage.provenance import code_version

        summary["code"] = code_version()
        summary = write_summary(self.run_dir, summary)
        self.callbacks.on_run_end(self, summary)
        return summary


__all__ = ["Experiment", "TrainingError"]
