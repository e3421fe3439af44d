"""A run's folder and what may continue it: naming, creation, `resume=` checks, atomic small
writes, summary.json and the phase records of older checkpoints.

    <run>/config.json, config.yaml   the resolved configuration (config.json is authoritative)
    <run>/metrics.csv                long-format metrics (eama.storage.metrics_log)
    <run>/checkpoints/<name>.pt      last.pt every train.checkpoint_every epochs, one per phase end
    <run>/summary.json               written last: its presence means the run finished
    <run>/.writer.lock               held (fcntl) by the one process training the run (`WriterLock`)

Policy (docs/training.md "Run folders"): a run folder is never overwritten; `resume=` continues the
folder that holds the checkpoint, wherever it was moved, and only from its newest checkpoint.
"""
from __future__ import annotations

import collections
import csv
import datetime as _dt
import json
import os
import shutil
import sys
from pathlib import Path
from typing import Any

from eama.schema.config import Config, ConfigError, from_dict
from eama.storage.checkpoint import CheckpointError, checkpoint_epoch, load_checkpoint
from eama.storage.locks import RunDirError, WriterLock
from eama.storage.metrics_log import restore_long
from eama.utils.atomic import write_atomic
from eama.utils.cli import json_safe

SUMMARY = "summary.json"


def check_resume_overrides(overrides: list[str]) -> None:
    """`resume=` continues a run with the configuration saved in its checkpoint: any other
    override would be ignored, so it is an error (ConfigError) rather than silently dropped. `plugins=`
    is not ignored: it imports the run's outside modules, which its stored configuration only names."""
    keys = [o.split("=", 1)[0].lstrip("+") for o in overrides]
    values = [o.split("=", 1)[1] if "=" in o else "" for o in overrides]
    if any(k == "resume" and v not in ("", "null") for k, v in zip(keys, values)):
        extra = [o for o, k in zip(overrides, keys) if k not in ("resume", "plugins") and not k.startswith("hydra")]
        if extra:
            raise ConfigError(f"resume= continues a run with its saved configuration; these overrides would be "
                              f"ignored: {extra}. Drop them, or start a new run from the checkpoint with "
                              "teams.<team>.init_from=<checkpoint>")


def load_resumable(path: str) -> dict:
    """The checkpoint `resume=` continues from (a run folder or a file in its checkpoints/), checked
    so that resuming cannot write outside that run or discard results it holds (CheckpointError)."""
    ck = load_checkpoint(path)
    p = Path(ck["_path"]).resolve()
    missing = [k for k in ("counters", "rng") if k not in ck]
    missing += [f"{t} optimizer_state" for t, e in ck.get("teams", {}).items() if "optimizer_state" not in e]
    if missing:  # e.g. eama.results' exports of finished runs: weights only
        raise CheckpointError(f"resume={path!r}: {str(p)!r} has no {', '.join(missing)}: it holds weights, not a "
                              "training run to continue; start a new run from it with teams.<team>.init_from=")
    if p.parent.name != "checkpoints":
        raise CheckpointError(f"resume={path!r}: {str(p)!r} is not in a run folder's checkpoints/; resume takes "
                              "a run folder or <run>/checkpoints/<name>.pt (use init_from= to start a new run from "
                              "a loose checkpoint)")
    last = p.parent / "last.pt"
    if last.exists() and last.resolve() != p:
        try:
            ahead = checkpoint_epoch(last)
        except CheckpointError as err:  # unreadable: it holds nothing to protect
            ahead = -1
            print(f"eama: {str(last)!r} is unreadable ({err}); resuming from {str(p)!r} as asked (the run's next "
                  "checkpoint replaces it)", file=sys.stderr)
        if ahead > ck["counters"]["epoch"]:
            raise CheckpointError(f"resume={path!r} is at epoch {ck['counters']['epoch']} but this run's last.pt is "
                                  f"at epoch {ahead}: resuming would drop and overwrite the later results; resume "
                                  "the run folder itself, or start a new run from this checkpoint with init_from=")
    saved = ck.get("phases")
    now = from_dict(ck["config"], f"checkpoint {ck['_path']!r}").phases()
    if saved is not None and saved != now:
        raise CheckpointError(f"resume={path!r}: the checkpoint's curriculum phases {saved} differ from the ones "
                              f"this version derives from its configuration {now}; start a new run with init_from=")
    c, total = ck["counters"], sum(ph["epochs"] for ph in now)
    if saved is None and (c["phase_index"] > len(now) or (c["phase_index"] == len(now) and c["epoch"] < total)):
        raise CheckpointError(f"resume={path!r}: the checkpoint is in phase {ck['counters']['phase_index']} of a "
                              f"curriculum this version runs in {len(now)} phase(s) (an older checkpoint); start "
                              "a new run with init_from=")
    return ck


def run_name(cfg: Config, stamp: str | bool | None = None) -> str:
    """`<experiment>-<scenario>-<arch>-s<seed>-<time>`; `<arch>` per team is the architecture for a
    team on the curriculum and `<arch>.<reward>` for one on a fixed reward (e.g. mat-mlp.composite).
    `stamp`: the time part (None: now; False: none)."""
    arch = "-".join(tc.arch if (tc.curriculum and cfg.curriculum.name == "two_stage") else f"{tc.arch}.{tc.reward}"
                    for tc in (cfg.teams.ants, cfg.teams.bugs))
    name = f"{cfg.experiment}-{cfg.scenario.label}-{arch}-s{cfg.seed}"
    if stamp is False:
        return name
    return f"{name}-{stamp or _dt.datetime.now().strftime('%Y%m%d-%H%M%S')}"


def resume_run_dir(checkpoint: str | os.PathLike) -> Path:
    """The run folder that holds a resumable checkpoint file (<run>/checkpoints/<name>.pt), wherever it
    was moved: the one rule for where `resume=` writes (train.py's Hydra output folder uses it too)."""
    return Path(checkpoint).resolve().parent.parent


def planned_run_dir(cfg: Config, resume_ckpt: dict | None) -> Path | None:
    """The run folder this run will use (None: auto-named at creation); nothing is created.
    Raises RunDirError for an explicit run_dir that exists and is not empty."""
    if resume_ckpt is not None:  # the folder that holds the checkpoint, wherever it was moved
        return resume_run_dir(resume_ckpt["_path"])
    if cfg.run_dir:
        p = Path(cfg.run_dir)
        if p.exists() and not p.is_dir():
            raise RunDirError(f"run_dir={str(p)!r} is an existing file, not a folder; pick a folder to write the run "
                              "into (the file is left as it is)")
        if p.exists() and any(p.iterdir()):
            raise RunDirError(f"run folder {str(p)!r} already exists and is not empty; runs are never "
                              "overwritten (pick another run_dir, or resume=<folder> to continue it)")
        return p
    return None


def make_run_dir(cfg: Config, resume_ckpt: dict | None) -> tuple[Path, WriterLock]:
    """Create the run folder (and its checkpoints/) and take its writer lock (RunLockedError when another
    process holds it); a resumed one then loses its stale temp files and gets its long metrics.csv back."""
    p = planned_run_dir(cfg, resume_ckpt)  # checked again: it may have filled up while the models were built
    if p is None:
        base = Path(cfg.runs_root) / run_name(cfg)
        base.parent.mkdir(parents=True, exist_ok=True)
        p, i = base, 1
        while True:  # same second, same settings (parallel jobs): the mkdir that succeeds owns the folder
            try:
                p.mkdir()
                break
            except FileExistsError:
                p, i = Path(f"{base}-{i}"), i + 1
    p.mkdir(parents=True, exist_ok=True)
    lock = WriterLock(p)  # before anything is written or removed there
    if resume_ckpt is not None:
        try:
            check_not_overtaken(resume_ckpt)
        except CheckpointError:
            lock.release()
            raise
    (p / "checkpoints").mkdir(parents=True, exist_ok=True)
    if resume_ckpt is not None:
        remove_temp_files(p)
        try:  # a run exported in flight keeps its metrics compact (eama.results): metrics.csv back first
            restore_long(p)
        except ValueError as err:  # both metrics files, with other rows: said in one line, nothing touched
            lock.release()
            raise RunDirError(str(err)) from None
    return p, lock


def check_not_overtaken(resume_ckpt: dict) -> None:
    """CheckpointError if the run moved on after `resume_ckpt` was read: a writer still stopping (after a
    SIGTERM it ends its epoch, saves and only then lets go of the lock) may have saved a later epoch
    while this process was building its models. Called with the writer lock held, so nothing moves now."""
    p = Path(resume_ckpt["_path"])
    have = resume_ckpt["counters"]["epoch"]
    for f in dict.fromkeys([p, p.parent / "last.pt"]):
        if not f.is_file():
            continue
        try:
            now = checkpoint_epoch(f)
        except CheckpointError:  # unreadable: load_resumable said so already
            continue
        if now > have:
            raise CheckpointError(f"resume: {str(f)!r} reached epoch {now} while this process was starting from "
                                  f"epoch {have} (the run's previous writer saved it on its way out); resume again "
                                  "to continue from there, nothing was changed")


def remove_temp_files(run_dir: Path) -> None:
    """Remove the temp files a killed writer left (checkpoints, metrics.csv, summary.json, configs):
    they are never read, and only the process that made one could have finished it."""
    stale = sorted(run_dir.glob("checkpoints/.*.tmp")) + sorted(run_dir.glob(".*.tmp")) + sorted(run_dir.glob("*.csv.tmp"))
    for f in stale:  # a killed export's temp is a folder (eama/studies/export.py _save)
        shutil.rmtree(f) if f.is_dir() and not f.is_symlink() else f.unlink()
    if stale:
        print(f"eama: removed {len(stale)} temp file(s) left by an interrupted write: "
              f"{[str(f.relative_to(run_dir)) for f in stale]}", file=sys.stderr)


SUMMARY_PATHS = ("run_dir", "checkpoint", "metrics", "curves", "strip", "video")  # summary.json's path entries


def relocate_summary(summary: dict, run_dir: Path) -> dict:
    """A summary read from `run_dir` with the paths it recorded under its old folder (a training stores
    absolute paths; a copied or moved run would name where it was trained) rebased onto `run_dir`; an
    exported one's paths, relative to its folder (eama/studies/portable.py), joined onto it."""
    old = summary.get("run_dir")
    if not isinstance(old, str) or Path(old) == Path(run_dir):
        return summary
    new = str(run_dir)
    relative = not Path(old).is_absolute()

    def rebase(v, key=None):
        if isinstance(v, str) and (v == old or v.startswith(old + "/")):
            return new + v[len(old):]
        if isinstance(v, str) and relative and key in SUMMARY_PATHS and not Path(v).is_absolute():
            return str(Path(new) / v) if v != "." else new
        if isinstance(v, dict):
            return {k: rebase(x, k) for k, x in v.items()}
        if isinstance(v, list):
            return [rebase(x, key) for x in v]
        return v

    return rebase(summary)


def read_summary(run_dir: Path, phases: list[dict]) -> dict | None:
    """summary.json if it is there, parses and lists every phase (else None: write it again), its paths
    rebased onto `run_dir` (relocate_summary)."""
    try:
        done = json.loads((run_dir / SUMMARY).read_text())
    except (OSError, ValueError):
        return None
    names = [ph.get("name") for ph in done.get("phases", [])] if isinstance(done, dict) else None
    return relocate_summary(done, run_dir) if names == [p["name"] for p in phases] else None


def run_summary(run_dir: Path, phase_results: list[dict], counters: dict, csv: bool) -> dict[str, Any]:
    """A finished run's summary.json before its curves, video and code version: each phase's
    checkpoint and evaluation, the last checkpoint, the metrics file and the counters."""
    ckdir = Path(run_dir) / "checkpoints"
    phases = [{"name": r["name"], "stages": r["stages"], "checkpoint": str(ckdir / f"{r['name']}.pt"),
               **({"eval": r["eval"]} if "eval" in r else {})} for r in phase_results]
    return {"run_dir": str(run_dir), "phases": phases, "checkpoint": str(ckdir / "last.pt"),
            "metrics": str(Path(run_dir) / "metrics.csv") if csv else None, "counters": dict(counters)}


def write_summary(run_dir: Path, summary: dict) -> dict:
    """summary.json, atomically and without NaN (json_safe); returns what was written."""
    summary = json_safe(summary)
    write_atomic(run_dir / SUMMARY, json.dumps(summary, indent=1, default=str, allow_nan=False))
    return summary


def phase_results_from_metrics(run_dir: Path, phases: list[dict], counters: dict, eval_episodes: int) -> list[dict]:
    """Phase records of a checkpoint written before they were stored: each finished phase's
    eval/* rows at its last epoch in metrics.csv. A phase whose evaluation is missing there
    counts as pending only if it is the checkpoint's own phase end (it is then redone)."""
    from eama.utils.stats import wilson_interval

    rows: dict[tuple[int, str], dict[str, float]] = collections.defaultdict(dict)
    path = run_dir / "metrics.csv"
    if path.exists():
        with open(path, newline="") as f:
            for r in csv.reader(f):
                if len(r) == 5 and r[3].startswith("eval/"):
                    try:
                        rows[(int(r[0]), r[2])][r[3]] = float(r[4])
                    except ValueError:
                        pass
    out: list[dict[str, Any]] = []
    end, c = 0, counters
    for pi in range(min(c["phase_index"], len(phases))):
        ph = phases[pi]
        end += ph["epochs"]
        info: dict[str, Any] = {"name": ph["name"], "stages": ph["stages"]}
        ev = rows.get((end, ph["name"]), {})
        if "eval/physics_resets_skipped" in ev:  # the last of an evaluation's rows: all are there
            n = int(ev.get("eval/episodes", 0))
            ev["eval/ants_win_ci95"] = json_safe(list(wilson_interval(round(ev.get("eval/ants_win_rate", 0) * n), n)))
            info["eval"] = ev
        elif eval_episodes > 0 and pi == c["phase_index"] - 1 and c["epoch"] == end:
            break
        out.append(info)
    return out


__all__ = ["SUMMARY", "check_resume_overrides", "load_resumable",
           "make_run_dir", "phase_results_from_metrics", "planned_run_dir", "read_summary", "resume_run_dir",
           "relocate_summary", "remove_temp_files", "run_name", "run_summary", "write_atomic", "write_summary"]
