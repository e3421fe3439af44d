"""`Experiment`: one training run of both teams (BenchMARL-style, importable).

Reads top to bottom in TorchRL script order: config -> env -> modules -> collector -> loss ->
loop -> evaluation. Both teams act in the same batched env (one TensorDictSequential policy),
and each team has its own ClipPPOLoss + Adam on the same collected batch (eama.algo.ppo).

    from eama.experiment import Experiment
    exp = Experiment.from_overrides(["experiment=smoke", "scenario=3a2b", "arch=mlp"])
    summary = exp.run()

The curriculum is a list of phases (Config.phases()): each phase builds the env with its per-team
rewards and continues from the previous phase's weights (stage 2 starts from the stage-1
checkpoint, which is also written to checkpoints/stage1.pt).
"""
from __future__ import annotations

import collections
import copy
import csv
import datetime as _dt
import functools
import json
import os
import random
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential

from eama import faults
from eama.algo.ppo import TeamPPO, ppo_step
from eama.checkpoint import (
    FORMAT,
    CheckpointError,
    check_profile,
    load_checkpoint,
    nonfinite_weights,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from eama.cli import json_safe
from eama.config import TEAMS, Config, ConfigError, from_dict
from eama.envs.arena import reward_terms
from eama.models import TeamPolicy, make_team_policy

CONF_DIR = Path(__file__).resolve().parent / "conf"  # shipped inside the package


RECENT = 200  # episodes in the logged win/draw/loss window (checkpointed as counters["recent_outcomes"])
INIT_ONLY_KWARGS = frozenset({"std_init"})  # model kwargs that only shape the initialisation


class RunDirError(FileExistsError):
    """The run folder exists and is not empty (runs are never overwritten)."""


class TrainingError(RuntimeError):
    """Training stopped because going on would only produce garbage (non-finite weights, physics
    diverging in most worlds). The run folder keeps its last good checkpoint and metrics."""


def compose_config(overrides: list[str] | None = None) -> Config:
    """Compose eama/conf/ with Hydra's compose API (as `python -m eama.train` would) and validate it."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=list(overrides or []))
    from eama.config import to_config

    return to_config(cfg)


def check_resume_overrides(overrides: list[str]) -> None:
    """`resume=` continues a run with the configuration saved in its checkpoint: any other
    override would be ignored, so it is an error (ConfigError) rather than silently dropped."""
    keys = [o.split("=", 1)[0].lstrip("+") for o in overrides]
    values = [o.split("=", 1)[1] if "=" in o else "" for o in overrides]
    if any(k == "resume" and v not in ("", "null") for k, v in zip(keys, values)):
        extra = [o for o, k in zip(overrides, keys) if k != "resume" and not k.startswith("hydra")]
        if extra:
            raise ConfigError(f"resume= continues a run with its saved configuration; these overrides would be "
                              f"ignored: {extra}. Drop them, or start a new run from the checkpoint with "
                              "teams.<team>.init_from=<checkpoint>")


def _load_resumable(path: str) -> dict:
    """The checkpoint `resume=` continues from (a run folder or a file in its checkpoints/), checked
    so that resuming cannot write outside that run or discard results it holds (CheckpointError)."""
    ck = load_checkpoint(path)
    p = Path(ck["_path"]).resolve()
    if p.parent.name != "checkpoints":
        raise CheckpointError(f"resume={path!r}: {str(p)!r} is not in a run folder's checkpoints/; resume takes "
                              "a run folder or <run>/checkpoints/<name>.pt (use init_from= to start a new run from "
                              "a loose checkpoint)")
    last = p.parent / "last.pt"
    if last.exists() and last.resolve() != p:
        ahead = load_checkpoint(last)["counters"]["epoch"]
        if ahead > ck["counters"]["epoch"]:
            raise CheckpointError(f"resume={path!r} is at epoch {ck['counters']['epoch']} but this run's last.pt is "
                                  f"at epoch {ahead}: resuming would drop and overwrite the later results; resume "
                                  "the run folder itself, or start a new run from this checkpoint with init_from=")
    saved = ck.get("phases")
    now = from_dict(ck["config"]).phases()
    if saved is not None and saved != now:
        raise CheckpointError(f"resume={path!r}: the checkpoint's curriculum phases {saved} differ from the ones "
                              f"this version derives from its configuration {now}; start a new run with init_from=")
    c, total = ck["counters"], sum(ph["epochs"] for ph in now)
    if saved is None and (c["phase_index"] > len(now) or (c["phase_index"] == len(now) and c["epoch"] < total)):
        raise CheckpointError(f"resume={path!r}: the checkpoint is in phase {ck['counters']['phase_index']} of a "
                              f"curriculum this version runs in {len(now)} phase(s) (an older checkpoint); start "
                              "a new run with init_from=")
    return ck


def _write_atomic(path: Path, text: str) -> None:
    """Write a small text file so that a kill leaves either the old or the new file, never half of one."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def make_env_fn(cfg: Config, stages: dict[str, str], num_envs: int, seed: int):
    """A picklable env constructor (multi-process collectors call it in each worker)."""
    from eama.envs import make_env

    return functools.partial(make_env, cfg.scenario.label, num_envs=num_envs, seed=seed, device=cfg.device,
                             ants_reward=stages["ants"], bugs_reward=stages["bugs"], **arena_overrides(cfg))


def arena_overrides(cfg: Config) -> dict:
    """The run's arena as `make_env` keywords: its profile and its scenario.env overrides (what
    eama.checkpoint.env_overrides reads back from a checkpoint)."""
    return {"profile": cfg.profile, **dict(cfg.scenario.env)}


def _worker_env(seed: int, parent_pid: int, env_fn):
    """Build a collector worker's env after seeding the worker's own RNGs (torch, numpy, python).

    A spawned worker process starts from OS entropy, and its policy samples the actions: without
    this, `collector.num_workers > 1` runs differ from the first batch on. Called in the parent
    process (TorchRL may build an env there for its specs), it leaves the parent's RNGs alone."""
    if os.getpid() != parent_pid:
        random.seed(seed)
        np.random.seed(seed)
        torch.manual_seed(seed)
    return env_fn()


class Experiment:
    def __init__(self, cfg: Config) -> None:
        # ---- config: everything that can fail is checked here, before any work -------------
        self.resume_ckpt = None
        if cfg.resume:
            self.resume_ckpt = _load_resumable(cfg.resume)
            resume_path = cfg.resume
            cfg = from_dict(self.resume_ckpt["config"])
            cfg.resume = resume_path
        self.cfg = cfg.validate()
        self.phases = cfg.phases()
        self.scenario = cfg.scenario.label
        self.init_ckpts = {}
        for team in TEAMS:
            src = cfg.team(team).init_from
            if src and self.resume_ckpt is None:
                ck = load_checkpoint(src, scenario=self.scenario, teams=[team])
                check_profile(ck, cfg.profile)
                if ck["teams"][team]["arch"] != cfg.team(team).arch:
                    raise CheckpointError(f"teams.{team}.init_from={src!r} holds a {ck['teams'][team]['arch']!r} "
                                          f"model but teams.{team}.arch={cfg.team(team).arch!r}")
                self.init_ckpts[team] = ck
        self._run_dir_path()  # an explicit run_dir that is taken fails here, before any work
        if os.environ.get("EAMA_FAULT"):
            faults.parse(os.environ["EAMA_FAULT"])  # a malformed test hook fails here, before any work
        torch.set_num_threads(cfg.train.torch_threads)
        self._seed(cfg.seed)

        # ---- env (phase 0's; only its specs are used here) --------------------------------
        env = make_env_fn(cfg, self.phases[0]["stages"], 1, cfg.seed)()
        self.team_sizes = dict(env.team_sizes)
        self.episode_steps = env.cfg.arena.episode_steps

        # ---- modules (init_from weights loaded and checked before the run folder exists) ----
        self.policies: dict[str, TeamPolicy] = {}
        self.init_states: dict[str, dict] = {}
        try:
            for team in TEAMS:
                tc = cfg.team(team)
                pol = make_team_policy(tc.arch, team, env, **tc.model_kwargs())
                self.init_states[team] = copy.deepcopy(pol.model.state_dict())
                if team in self.init_ckpts:
                    entry = self.init_ckpts[team]["teams"][team]
                    self._load_model(pol, entry, team, source=self.init_ckpts[team]["_path"])
                    # Keep the original initialisation (the attribution baseline) of the loaded lineage.
                    self.init_states[team] = entry["init_model_state"]
                self.policies[team] = pol
        finally:
            env.close()
        self.policy = TensorDictSequential(*(self.policies[t].actor for t in TEAMS))

        # ---- loss / optimisers ------------------------------------------------------------
        self.trainers = {t: TeamPPO(self.policies[t], cfg.algo, lr=cfg.team(t).lr, frozen=cfg.team(t).frozen)
                         for t in TEAMS}
        self.counters = {"epoch": 0, "frames": 0, "phase_index": 0, "phase_epoch": 0, "episodes": 0,
                         "wall_time_s": 0.0}
        self._recent: collections.deque = collections.deque(maxlen=RECENT)  # recent episode outcomes
        # One record per finished phase ({name, stages, eval}), appended once its end-of-phase
        # evaluation is logged; checkpointed, so summary.json lists every phase after any resume.
        self.phase_results: list[dict] | None = []
        if self.resume_ckpt is not None:
            self._restore(self.resume_ckpt)
        self.run_dir = self._make_run_dir()  # only now, with everything built and checked
        self._loggers_open = False

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def from_overrides(cls, overrides: list[str] | None = None) -> "Experiment":
        check_resume_overrides(overrides or [])
        return cls(compose_config(overrides))

    def _seed(self, seed: int) -> None:
        random.seed(seed)
        np.random.seed(seed)
        torch.manual_seed(seed)

    def _run_dir_path(self) -> Path | None:
        """The run folder this run will use (None: auto-named at creation); nothing is created.
        Raises RunDirError for an explicit run_dir that exists and is not empty."""
        cfg = self.cfg
        if self.resume_ckpt is not None:  # the folder that holds the checkpoint, wherever it was moved
            return Path(self.resume_ckpt["_path"]).resolve().parent.parent
        if cfg.run_dir:
            p = Path(cfg.run_dir)
            if p.exists() and (not p.is_dir() or any(p.iterdir())):
                raise RunDirError(f"run folder {str(p)!r} already exists and is not empty; runs are never "
                                  "overwritten (pick another run_dir, or resume=<folder> to continue it)")
            return p
        return None

    def _make_run_dir(self) -> Path:
        cfg = self.cfg
        p = self._run_dir_path()  # checked again: it may have filled up while the models were built
        if p is None:
            stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
            # "<arch>" for a team on the curriculum, "<arch>.<stage>" for one on a fixed reward.
            arch = "-".join(tc.arch if (tc.curriculum and cfg.curriculum.name == "two_stage") else f"{tc.arch}.{tc.stage}"
                            for tc in (cfg.teams.ants, cfg.teams.bugs))
            base = Path(cfg.runs_root) / f"{cfg.experiment}-{self.scenario}-{arch}-s{cfg.seed}-{stamp}"
            p, i = base, 1
            while p.exists():  # same second, same settings (multirun): never reuse a folder
                p, i = Path(f"{base}-{i}"), i + 1
        (p / "checkpoints").mkdir(parents=True, exist_ok=True)
        if self.resume_ckpt is not None:
            self._remove_temp_files(p)
        return p

    @staticmethod
    def _remove_temp_files(run_dir: Path) -> None:
        """Remove the temp files a killed writer left (checkpoints, metrics.csv, summary.json, configs):
        they are never read, and only the process that made one could have finished it."""
        stale = sorted(run_dir.glob("checkpoints/.*.tmp")) + sorted(run_dir.glob(".*.tmp")) + sorted(run_dir.glob("*.csv.tmp"))
        for f in stale:
            f.unlink()
        if stale:
            print(f"eama: removed {len(stale)} temp file(s) left by an interrupted write: "
                  f"{[str(f.relative_to(run_dir)) for f in stale]}", file=sys.stderr)

    @staticmethod
    def _load_model(pol: TeamPolicy, entry: dict, team: str, source: str | None = None) -> None:
        """Load a checkpoint entry's weights into `pol`; CheckpointError if the models differ.

        Constructor kwargs in INIT_ONLY_KWARGS (std_init: the initial log-std, overwritten by the
        loaded weights) are not compared; checkpoints written by mat_checkpoint() omit them.
        """
        where = f" ({source})" if source else ""
        ck_kw = {k: v for k, v in dict(entry["model_kwargs"]).items() if k not in INIT_ONLY_KWARGS}
        cfg_kw = {k: v for k, v in dict(pol.model_kwargs).items() if k not in INIT_ONLY_KWARGS}
        if ck_kw != cfg_kw:
            diff = {k: (ck_kw.get(k), cfg_kw.get(k)) for k in set(ck_kw) | set(cfg_kw) if ck_kw.get(k) != cfg_kw.get(k)}
            raise CheckpointError(f"team {team!r}{where}: checkpoint model differs from this config's "
                                  f"(checkpoint, config): {diff}")
        try:
            pol.model.load_state_dict(entry["model_state"])
        except RuntimeError as err:
            raise CheckpointError(f"team {team!r}{where}: checkpoint weights do not fit this config's model: "
                                  f"{err}") from None

    def _restore(self, ck: dict) -> None:
        for team in TEAMS:
            entry = ck["teams"][team]
            self._load_model(self.policies[team], entry, team)
            self.init_states[team] = entry["init_model_state"]
            self.trainers[team].load_state_dict(entry)
        counters = dict(ck["counters"])
        self._recent.clear()
        self._recent.extend(counters.pop("recent_outcomes", []))
        self.counters.update(counters)
        set_rng_state(ck["rng"])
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
                        "init_model_state": self.init_states[t], **tr.state_dict(), "frozen": tr.frozen,
                        "stage": self._stages.get(t) if hasattr(self, "_stages") else None}
        return {"format": FORMAT, "scenario": self.scenario, "num_ants": self.team_sizes["ants"],
                "num_bugs": self.team_sizes["bugs"], "config": self.cfg.to_dict(), "teams": teams,
                "counters": {**self.counters, "recent_outcomes": list(self._recent)}, "rng": rng_state(),
                "run_dir": str(self.run_dir), "phases": self.phases, "phase_results": list(self.phase_results or [])}

    def save(self, name: str = "last") -> Path:
        path = save_checkpoint(self.checkpoint(), self.run_dir / "checkpoints" / f"{name}.pt")
        self._saved_epoch = self.counters["epoch"]
        return path

    def _check_physics(self, resets: float, world_steps: int) -> None:
        """TrainingError when most world-steps of a batch end in a physics reset: such a batch is
        length-1 non-episodes, and training on it would only hide the broken physics settings."""
        limit = self.cfg.train.max_physics_reset_fraction
        if resets > limit * world_steps:
            raise TrainingError(
                f"epoch {self.counters['epoch'] + 1}: physics diverged in {resets:.0f} of {world_steps} world-steps "
                f"({resets / world_steps:.0%}), more than train.max_physics_reset_fraction={limit:g}; check the "
                f"arena's physics settings (scenario.env: {dict(self.cfg.scenario.env) or 'defaults'}); nothing of "
                "this epoch is trained on or saved")

    def _check_finite_weights(self) -> None:
        """TrainingError if an update left NaN/inf in a model (the next collection would feed NaN
        actions to the env, and no checkpoint may hold them)."""
        for t, pol in self.policies.items():
            bad = nonfinite_weights({"teams": {t: {"model_state": pol.model.state_dict()}}})
            if bad:
                saved = getattr(self, "_saved_epoch", None)
                saved = "none written yet" if saved is None else f"epoch {saved}"
                raise TrainingError(
                    f"epoch {self.counters['epoch'] + 1}: the {t} team's weights hold NaN/inf after the update "
                    f"({', '.join(b.split('/', 1)[1] for b in bad[:3])}) at lr {self.trainers[t].lr:g}; nothing of "
                    f"this epoch is saved (last checkpoint: {saved}); lower teams.{t}.lr / algo.lr and start "
                    "again (init_from= the last checkpoint keeps its weights)")

    # ------------------------------------------------------------------ collector
    def _make_collector(self, stages: dict[str, str]):
        from torchrl.collectors import Collector, MultiSyncCollector

        cfg = self.cfg
        frames = cfg.frames_per_batch
        seed = cfg.seed + 7919 * (self.counters["epoch"] + 1)  # fresh episodes on every (re)start
        if cfg.collector.num_workers == 1:
            env = make_env_fn(cfg, stages, cfg.collector.num_envs, seed)()
            return Collector(env, self.policy, frames_per_batch=frames, total_frames=-1,
                             auto_register_policy_transforms=False)
        w = cfg.collector.num_workers
        fns = [functools.partial(_worker_env, seed + 104729 * i, os.getpid(),
                                 make_env_fn(cfg, stages, cfg.collector.num_envs // w, seed + 104729 * i))
               for i in range(w)]
        from torchrl.weight_update import SharedMemWeightSyncScheme

        # atomic: workers act with a private copy refreshed by update_policy_weights_() after each
        # update, never with half-updated weights.
        return MultiSyncCollector(fns, self.policy, frames_per_batch=frames, total_frames=-1,
                                  auto_register_policy_transforms=False, cat_results="stack",
                                  weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)})

    # ------------------------------------------------------------------ logging
    def _open_loggers(self) -> None:
        cfg = self.cfg
        _write_atomic(self.run_dir / "config.json", json.dumps(cfg.to_dict(), indent=1))
        try:
            from omegaconf import OmegaConf

            _write_atomic(self.run_dir / "config.yaml", OmegaConf.to_yaml(OmegaConf.create(cfg.to_dict())))
        except Exception:  # the JSON copy is authoritative
            pass
        self._csv_path = self.run_dir / "metrics.csv"
        if self.resume_ckpt is not None and self._csv_path.exists():
            pending = self._pending_phase()
            self._truncate_metrics(self.counters["epoch"], pending["name"] if pending else None)
        new = not self._csv_path.exists()
        self._csv_file = open(self._csv_path, "a", newline="") if cfg.logger.csv else None
        if self._csv_file is not None:
            self._csv = csv.writer(self._csv_file)
            if new:
                self._csv.writerow(["epoch", "frames", "phase", "name", "value"])
        self._wandb = None
        if cfg.logger.wandb and cfg.logger.wandb_mode != "disabled":
            import wandb

            self._wandb = wandb.init(project=cfg.logger.project, mode=cfg.logger.wandb_mode, dir=str(self.run_dir),
                                     name=self.run_dir.name, config=cfg.to_dict(), reinit="finish_previous")
        self._loggers_open = True

    def _truncate_metrics(self, epoch: int, pending_eval: str | None = None) -> None:
        """Drop the rows a killed run logged after its last checkpoint (epochs > `epoch`), the rows of
        a phase-end evaluation it had not finished (`pending_eval`: that phase's eval/* rows at
        `epoch`) and a torn last line: the resumed run logs them again. Rewritten atomically."""
        with open(self._csv_path, newline="") as f:
            rows = list(csv.reader(f))

        def keep_row(r: list[str]) -> bool:
            try:
                e, _ = int(r[0]), float(r[4])
            except (ValueError, IndexError):
                return False  # a line cut short by the kill
            if len(r) != 5 or e > epoch:
                return False
            return not (pending_eval and e == epoch and r[2] == pending_eval and r[3].startswith("eval/"))

        keep = rows[:1] + [r for r in rows[1:] if keep_row(r)]
        if len(keep) == len(rows):
            return
        tmp = self._csv_path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            csv.writer(f).writerows(keep)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self._csv_path)
        print(f"eama: metrics.csv: dropped {len(rows) - len(keep)} rows logged after the last checkpoint "
              f"(epoch {epoch}); they are logged again", file=sys.stderr)

    def log(self, metrics: dict[str, Any], phase: str) -> None:
        c = self.counters
        if self._csv_file is not None:
            for k, v in metrics.items():
                if isinstance(v, (int, float)) and np.isfinite(v):  # e.g. no rate over 0 episodes
                    self._csv.writerow([c["epoch"], c["frames"], phase, k, f"{float(v):.6g}"])
            self._csv_file.flush()
        if self._wandb is not None:
            self._wandb.log({k: v for k, v in metrics.items() if isinstance(v, (int, float)) and np.isfinite(v)},
                            step=c["epoch"])

    def _close_loggers(self) -> None:
        if self._csv_file is not None:
            self._csv_file.close()
        if self._wandb is not None:
            self._wandb.finish()
        self._loggers_open = False

    # ------------------------------------------------------------------ collection statistics
    def _reset_episode_stats(self, num_envs: int) -> None:
        self._ret = {t: torch.zeros(num_envs, n) for t, n in self.team_sizes.items()}
        self._len = torch.zeros(num_envs, dtype=torch.long)
        # episode step (1-based) of each team's first elimination in the running episode; 0: none yet
        self._first_out = {t: torch.zeros(num_envs, dtype=torch.long) for t in self.team_sizes}
        from eama.probes import StageOneProbe  # stage-1 reward of every team, for the study figures

        self._probe = StageOneProbe(self.team_sizes, num_envs, profile=self.cfg.profile)

    @torch.no_grad()
    def collection_metrics(self, data: TensorDictBase) -> dict[str, float]:
        """Per-team reward (live agent-steps) and reward terms; finished episodes' returns, length,
        outcome and elimination ranks; win/draw/loss rates over the last 200 episodes.

        Elimination order, from the (team, "info", "alive") transitions (alive at t, not alive at t+1) of the
        episodes finished this epoch with a game result (physics resets left out), tracked across
        batches: collection/first_out_{ants,bugs} (fraction of episodes whose first elimination
        includes an agent of that team; a simultaneous ant and bug elimination counts for both),
        collection/first_out_none (no elimination at all), and collection/{team}/first_elimination_step
        (mean episode step of the team's first elimination, over the episodes in which it lost one).

        World-steps cut short by a physics reset are counted (collection/physics_resets) and left out
        of the per-step rewards and of every episode statistic (returns, lengths, ranks, outcomes),
        as evaluation does: a reset is no game result."""
        m: dict[str, float] = {}
        nxt = data["next"]
        B, T = data.batch_size[:2]
        done = nxt["done"].reshape(B, T)
        outcome = nxt["outcome"].reshape(B, T)
        # world-steps cut short by a physics reset (zero rewards, no game result); an episode end
        # without an outcome is one too
        reset = nxt.get("physics_reset", torch.zeros(B, T, dtype=torch.bool)).reshape(B, T).bool()
        reset = reset | (done.bool() & (outcome == 0))
        m["collection/physics_resets"] = float(reset.sum())
        for t in TEAMS:
            alive = data[t, "info", "alive"].bool()
            live = alive & ~reset[:, :, None, None]
            r = nxt[t, "reward"]
            m[f"collection/{t}/reward"] = float(r[live].mean()) if live.any() else 0.0
            for name, term in reward_terms(nxt, t).items():  # (t, "info", "reward_<name>")
                m[f"collection/{t}/reward/{name}"] = float(term[live].mean()) if live.any() else 0.0
            m[f"collection/{t}/alive_fraction"] = float(alive.float().mean())
        finished = collections.defaultdict(list)
        for s in range(T):
            for t in TEAMS:
                self._ret[t] += nxt[t, "reward"][:, s, :, 0]
            self._len += 1
            for t in TEAMS:
                out = (data[t, "info", "alive"][:, s].bool() & ~nxt[t, "info", "alive"][:, s].bool()).flatten(1).any(1).cpu()
                first = out & (self._first_out[t] == 0)
                self._first_out[t][first] = self._len[first]
            d = done[:, s]
            if d.any():
                idx = d.nonzero().flatten()
                real = idx[~reset[idx, s]]  # episodes with a game result
                for t in TEAMS:
                    finished[f"{t}/episode_reward"] += self._ret[t][real].mean(-1).tolist()
                    finished[f"{t}/rank"] += nxt[t, "info", "rank"][real, s].float().mean((-1, -2)).tolist()
                    self._ret[t][idx] = 0
                finished["episode_length"] += self._len[real].tolist()
                self._len[idx] = 0
                for i, o in zip(real.tolist(), outcome[real, s].tolist()):
                    self._recent.append(o)
                    finished["outcome"].append(o)
                    first = {t: int(self._first_out[t][i]) for t in TEAMS}
                    earliest = min((v for v in first.values() if v > 0), default=0)
                    for t in TEAMS:
                        finished[f"first_out_{t}"].append(float(earliest > 0 and first[t] == earliest))
                        if first[t] > 0:
                            finished[f"{t}/first_elimination_step"].append(first[t])
                    finished["first_out_none"].append(float(earliest == 0))
                for t in TEAMS:
                    self._first_out[t][idx] = 0
        self.counters["episodes"] += len(finished["episode_length"])
        for k, v in finished.items():
            if k != "outcome" and v:
                m[f"collection/{k}"] = sum(v) / len(v)
        m["collection/episodes_finished"] = float(len(finished["episode_length"]))
        if self._recent:
            n = len(self._recent)
            m["collection/ants_win_rate"] = sum(o == 1 for o in self._recent) / n
            m["collection/bugs_win_rate"] = sum(o == 2 for o in self._recent) / n
            m["collection/draw_rate"] = sum(o == 3 for o in self._recent) / n
        m.update(self._probe(data))  # collection/<team>/probe/stage1_* (eama/probes.py)
        return m

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, stages: dict[str, str], episodes: int | None = None) -> dict[str, Any]:
        from eama.evaluate import play_episodes

        episodes = self.cfg.eval.episodes if episodes is None else episodes
        env = make_env_fn(self.cfg, stages, self.cfg.eval.num_envs, self.cfg.seed + 99991)()
        recorder = None
        if self.cfg.eval.formation:  # formation metrics of the same episodes (eama/formation.py)
            from eama.formation import FormationRecorder

            recorder = FormationRecorder(env)
        try:
            s = play_episodes(recorder or env, self.policy, episodes)
        finally:
            env.close()
        out = {"eval/episodes": s["episodes"]}
        for k in ("ants_win_rate", "bugs_win_rate", "draw_rate", "mean_length", "mean_ants_return", "mean_bugs_return"):
            if k in s and np.isfinite(s[k]):  # no rates over 0 counted episodes
                out[f"eval/{k.replace('mean_', '')}"] = s[k]
        out["eval/physics_resets_skipped"] = s["physics_resets_skipped"]
        out["eval/ants_win_ci95"] = json_safe(s.get("ants_win_ci95"))
        if recorder is not None:
            out.update(recorder.summary(s["results"]))
        return out

    # ------------------------------------------------------------------ loop
    def run(self) -> dict[str, Any]:
        """Train every phase not yet done, evaluating at each phase end; write curves, video and
        summary.json. A resumed run first redoes a phase-end evaluation a kill interrupted, and a
        resumed finished run leaves a complete summary.json as it is."""
        cfg, c = self.cfg, self.counters
        if self.phase_results is None:
            self.phase_results = self._phase_results_from_metrics()
        if self._finished():
            done = self._read_summary()
            if done is not None:
                print(f"eama: {self.run_dir} has finished; summary.json is complete and left as it is", file=sys.stderr)
                return done
            return self._finish_run()  # killed after its last checkpoint: curves, video, summary
        total_epochs = sum(p["epochs"] for p in self.phases)
        self._open_loggers()
        from eama.provenance import record_session  # the code of this (re)start

        record_session(self.run_dir, c)
        pbar = None
        if cfg.logger.progress_bar:
            from tqdm import tqdm

            pbar = tqdm(total=total_epochs, initial=c["epoch"], unit="epoch", dynamic_ncols=True,
                        desc=f"{self.scenario} {cfg.teams.ants.arch}/{cfg.teams.bugs.arch}", file=sys.stdout)
        try:
            pending = self._pending_phase()
            if pending is not None:  # killed during its evaluation: the checkpoint holds that phase's end
                print(f"eama: redoing the evaluation after {pending['name']} that the kill interrupted", file=sys.stderr)
                self._end_phase(self.phases.index(pending))
            for pi in range(c["phase_index"], len(self.phases)):
                phase = self.phases[pi]
                self._stages = phase["stages"]
                if pi > 0 and c["phase_epoch"] == 0 and cfg.curriculum.reset_optimizer:
                    for team, tr in self.trainers.items():
                        # only a team whose reward changes starts afresh; frozen teams are left untouched
                        if not tr.frozen and phase["stages"][team] != self.phases[pi - 1]["stages"][team]:
                            tr.reset_optimizer()
                if c["phase_epoch"] < phase["epochs"]:
                    self._run_phase(phase, pbar)
                c["phase_index"], c["phase_epoch"] = pi + 1, 0
                self.save(phase["name"])  # the phase's training is safe before its evaluation starts
                self.save("last")
                self._end_phase(pi)
        finally:
            if pbar is not None:
                pbar.close()
            self._close_loggers()
        faults.point("summary", c["epoch"])
        return self._finish_run()

    def _end_phase(self, pi: int) -> None:
        """Phase-end evaluation of phase `pi` (its checkpoint is written), logged, then recorded in
        the phase and last checkpoints: a kill before that record makes a resume redo it."""
        phase = self.phases[pi]
        self._stages = phase["stages"]
        info: dict[str, Any] = {"name": phase["name"], "stages": phase["stages"]}
        if self.cfg.eval.episodes > 0:
            ev = self.evaluate(phase["stages"])
            faults.point("stage_eval", self.counters["epoch"])
            self.log(ev, phase["name"])
            info["eval"] = ev
        self.phase_results.append(info)
        self.save(phase["name"])
        self.save("last")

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

    def _summary_path(self) -> Path:
        return self.run_dir / "summary.json"

    def _read_summary(self) -> dict | None:
        """summary.json if it is there, parses and lists every phase (else None: write it again)."""
        try:
            done = json.loads(self._summary_path().read_text())
        except (OSError, ValueError):
            return None
        names = [ph.get("name") for ph in done.get("phases", [])] if isinstance(done, dict) else None
        return done if names == [p["name"] for p in self.phases] else None

    def _finish_run(self) -> dict[str, Any]:
        cfg, c = self.cfg, self.counters
        ckdir = self.run_dir / "checkpoints"
        summary: dict[str, Any] = {"run_dir": str(self.run_dir),
                                   "phases": [{"name": r["name"], "stages": r["stages"],
                                               "checkpoint": str(ckdir / f"{r['name']}.pt"),
                                               **({"eval": r["eval"]} if "eval" in r else {})}
                                              for r in self.phase_results]}
        summary["checkpoint"] = str(ckdir / "last.pt")
        summary["metrics"] = str(self.run_dir / "metrics.csv") if cfg.logger.csv else None
        summary["counters"] = dict(c)
        summary["curves"] = plot_curves(self.run_dir) if cfg.logger.csv else None
        if cfg.eval.video:
            from eama.evaluate import render_episode

            summary["video"] = render_episode(self.scenario, self.policy, str(self.run_dir), cfg.seed,
                                              arena_overrides(cfg))
        from eama.provenance import code_version

        summary["code"] = code_version()
        summary = json_safe(summary)
        _write_atomic(self._summary_path(), json.dumps(summary, indent=1, default=str, allow_nan=False))
        return summary

    def _phase_results_from_metrics(self) -> list[dict]:
        """Phase records of a checkpoint written before they were stored: each finished phase's
        eval/* rows at its last epoch in metrics.csv. A phase whose evaluation is missing there
        counts as pending only if it is the checkpoint's own phase end (it is then redone)."""
        from eama.evaluate import wilson_interval

        rows: dict[tuple[int, str], dict[str, float]] = collections.defaultdict(dict)
        path = self.run_dir / "metrics.csv"
        if path.exists():
            with open(path, newline="") as f:
                for r in csv.reader(f):
                    if len(r) == 5 and r[3].startswith("eval/"):
                        try:
                            rows[(int(r[0]), r[2])][r[3]] = float(r[4])
                        except ValueError:
                            pass
        out, end, c = [], 0, self.counters
        for pi in range(min(c["phase_index"], len(self.phases))):
            ph = self.phases[pi]
            end += ph["epochs"]
            info: dict[str, Any] = {"name": ph["name"], "stages": ph["stages"]}
            ev = rows.get((end, ph["name"]), {})
            if "eval/physics_resets_skipped" in ev:  # the last of an evaluation's rows: all are there
                n = int(ev.get("eval/episodes", 0))
                ev["eval/ants_win_ci95"] = json_safe(list(wilson_interval(round(ev.get("eval/ants_win_rate", 0) * n), n)))
                info["eval"] = ev
            elif self.cfg.eval.episodes > 0 and pi == c["phase_index"] - 1 and c["epoch"] == end:
                break
            out.append(info)
        return out

    def _run_phase(self, phase: dict, pbar) -> None:
        cfg, c = self.cfg, self.counters
        collector = self._make_collector(phase["stages"])
        self._reset_episode_stats(cfg.collector.num_envs)
        try:
            t0 = time.perf_counter()
            for data in collector:
                t_collect = time.perf_counter() - t0
                if data.ndim != 2:  # [num_envs, horizon]
                    data = data.reshape(cfg.collector.num_envs, -1)
                metrics = self.collection_metrics(data)
                self._check_physics(metrics["collection/physics_resets"], data.numel())
                t1 = time.perf_counter()
                faults.set_epoch(c["epoch"] + 1)
                torch.set_num_threads(cfg.train.update_threads)  # the simulation threads idle meanwhile
                metrics.update(ppo_step(self.trainers, data))
                torch.set_num_threads(cfg.train.torch_threads)
                self._check_finite_weights()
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
                self.log(metrics, phase["name"])
                if pbar is not None:
                    pbar.update(1)
                    pbar.set_postfix_str(
                        f"{phase['name']} fps={metrics['time/frames_per_s']:.0f} "
                        f"R_ants={metrics['collection/ants/reward']:.3f} R_bugs={metrics['collection/bugs/reward']:.3f} "
                        f"win={metrics.get('collection/ants_win_rate', float('nan')):.2f}")
                if cfg.logger.print_every and c["epoch"] % cfg.logger.print_every == 0:
                    print(json.dumps({"epoch": c["epoch"], **{k: round(v, 4) for k, v in metrics.items()
                                                              if isinstance(v, float)}}))
                # (not at the phase's last epoch: the phase-end evaluation follows, the same episodes)
                if (cfg.eval.every and c["epoch"] % cfg.eval.every == 0 and cfg.eval.episodes > 0
                        and c["phase_epoch"] < phase["epochs"]):
                    self.log(self.evaluate(phase["stages"]), phase["name"])
                if c["phase_epoch"] >= phase["epochs"]:
                    break
                if cfg.train.checkpoint_every and c["epoch"] % cfg.train.checkpoint_every == 0:
                    self.save("last")
                t0 = time.perf_counter()
        finally:
            collector.shutdown()


def read_metrics(run_dir: str | os.PathLike, phase: str | None = None) -> dict[str, list[tuple[int, float]]]:
    """metrics.csv (long format) -> {name: [(epoch, value), ...]}, optionally of one curriculum phase."""
    out: dict[str, list[tuple[int, float]]] = collections.defaultdict(list)
    with open(Path(run_dir) / "metrics.csv") as f:
        for row in csv.DictReader(f):
            if phase is None or row["phase"] == phase:
                out[row["name"]].append((int(row["epoch"]), float(row["value"])))
    return out


def metric_phases(run_dir: str | os.PathLike) -> list[str]:
    """The curriculum phases logged in metrics.csv, in order of appearance."""
    with open(Path(run_dir) / "metrics.csv") as f:
        return list(dict.fromkeys(row["phase"] for row in csv.DictReader(f)))


def plot_curves(run_dir: str | os.PathLike, out: str | os.PathLike | None = None) -> str | None:
    """curves.png: per-team reward, ants win rate, episode length, PPO KL over epochs."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    m = read_metrics(run_dir)
    panels = [("collection/{team}/reward", "reward per live agent-step"),
              ("collection/ants_win_rate", "ants win rate (last 200 episodes)"),
              ("collection/episode_length", "episode length"),
              ("train/{team}/kl", "KL (live agent-steps; drives the lr)")]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.2))
    for ax, (key, title) in zip(axes, panels):
        for team in (TEAMS if "{team}" in key else (None,)):
            name = key.format(team=team) if team else key
            if name in m:
                xs, ys = zip(*m[name])
                ax.plot(xs, ys, label=team or name.split("/")[-1])
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("epoch")
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(out) if out else Path(run_dir) / "curves.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


__all__ = ["Experiment", "compose_config", "make_env_fn", "metric_phases", "plot_curves", "read_metrics", "RunDirError",
           "TrainingError", "ConfigError", "CheckpointError"]
