"""Copy what the report and cross-play need into a folder meant for git, for `python -m eama.results`
(eama/results.py): per finished run its config, metrics, summary, provenance, curves and episode
strip, and its final team weights without the optimiser states;
per study its study.json. Unfinished runs are listed, not copied; a run exported before is exported
again over its old copy (a run's folder is its identity), and one whose summary.json changed (it was
trained again) is listed as replaced (git keeps the old one).

`--unfinished` also copies each unfinished run that has a checkpoint, whole (its checkpoint keeps the
optimiser states: it is resume state), so that a campaign on a machine that does not last (a session,
a preemptible node) goes on elsewhere: copy the exported runs back into a pool and re-run the sweep
command, which resumes them. Exported again once finished, the run's copy is replaced by its results
(weights only). An unfinished run never overwrites a finished export, nor an unfinished one at a
later epoch (resumed elsewhere and exported from there).

"""
from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import torch

from eama.storage.checkpoint import read_file
from eama.storage.metrics_log import COMPACT, read_metrics, write_compact
from eama.studies.folders import is_finished

RUN_FILES = ("config.json", "metrics.csv", "summary.json", "provenance.json", "curves.png", "episode_strip.png")
DROPPED = ("optimizer_state",)  # resume state, not results; the rest of a team entry is kept


def finished(run: Path) -> bool:
    return is_finished(run) and (run / "checkpoints" / "last.pt").is_file()


def export_weights(src: Path, dest: Path) -> None:
    """The checkpoint without optimiser states (it still loads for evaluate / cross-play / attribution)."""
    ck = read_file(src)
    for entry in ck.get("teams", {}).values():
        for key in DROPPED:
            entry.pop(key, None)
    dest.parent.mkdir(parents=True, exist_ok=True)
    # Through a path named as the target, not atomic_file's handle: torch names the archive inside after the
    # file ("last/"), so an export of unchanged weights stays byte-identical to the committed one. A temp
    # folder of its own per export, so two exports never share (or remove) each other's temp file.
    tmp_dir = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent))
    try:
        torch.save(ck, tmp_dir / dest.name)
        (tmp_dir / dest.name).replace(dest)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)


def checkpoint_epoch(path: Path) -> int:
    return int(read_file(path)["counters"]["epoch"])


def copy_run_files(run: Path, target: Path, compact: bool = False) -> None:
    """The run's files; with `compact` (a finished run) metrics.csv goes as metrics.csv.gz (an unfinished
    one keeps its metrics.csv: resuming appends to it)."""
    target.mkdir(parents=True, exist_ok=True)
    for name in RUN_FILES:
        if not (run / name).is_file():
            continue
        if compact and name == "metrics.csv":
            write_compact(run / name, target / COMPACT)
            (target / name).unlink(missing_ok=True)  # an earlier export's raw file: one format per run
        else:
            shutil.copy2(run / name, target / name)


def export(root: str | Path, dest: str | Path, unfinished: bool = False) -> dict[str, list[str]]:
    """Copy the finished runs of every scenario pool under `root` (root/runs/<scenario>/<run>) and every
    study's study.json to `dest`, keeping the layout; with `unfinished`, also each unfinished run that has
    a checkpoint, whole. Returns {"exported", "unfinished", "replaced", "in_flight"}: lists of run paths
    relative to `root` ("in_flight": the unfinished runs copied; "behind": unfinished runs not copied
    because `dest` holds a later checkpoint of them, e.g. exported from the machine that resumed them;
    "broken": finished runs not exported because their metrics.csv holds a damaged row, named on stderr)."""
    root, dest = Path(root), Path(dest)
    if dest.resolve() == root.resolve() or root.resolve() in dest.resolve().parents:
        raise ValueError(f"exporting {str(root)!r} into {str(dest)!r} would write into its own source; pick a "
                         "destination outside it (e.g. results/<campaign>)")
    pools = sorted(p for p in (root / "runs").glob("*") if p.is_dir()) if (root / "runs").is_dir() else []
    if not pools:
        raise SystemExit(f"eama.results: {str(root)!r} holds no run pool (expected {root}/runs/<scenario>/<run>/)")
    out: dict[str, list[str]] = {"exported": [], "unfinished": [], "replaced": [], "in_flight": [], "behind": [],
                                 "broken": []}
    for pool in pools:
        for run in sorted(p for p in pool.iterdir() if p.is_dir() and not p.name.startswith(".")):
            rel = run.relative_to(root)
            target = dest / rel
            if not finished(run):
                out["unfinished"].append(str(rel))
                ckpt = run / "checkpoints" / "last.pt"
                if unfinished and ckpt.is_file() and not (target / "summary.json").is_file():
                    there = target / "checkpoints" / "last.pt"
                    if there.is_file() and checkpoint_epoch(there) > checkpoint_epoch(ckpt):
                        out["behind"].append(str(rel))  # resumed elsewhere and exported from there: keep that
                        continue
                    (target / "checkpoints").mkdir(parents=True, exist_ok=True)
                    tmp = target / "checkpoints" / ".last.pt.tmp"
                    shutil.copy2(ckpt, tmp)  # whole: the optimiser states are what resuming needs
                    # The metrics after the checkpoint: copied before it, they could end short of its epoch
                    # (the resume drops rows past the checkpoint, it cannot restore missing ones).
                    copy_run_files(run, target)
                    tmp.replace(there)
                    out["in_flight"].append(str(rel))
                continue
            try:  # a damaged row is named here as status and resume name it, and the run is not exported
                read_metrics(run)
            except (OSError, ValueError) as err:
                print(f"eama.results: not exported: {err}", file=sys.stderr)
                out["broken"].append(str(rel))
                continue
            if (target / "summary.json").is_file() and (target / "summary.json").read_bytes() != (run / "summary.json").read_bytes():
                out["replaced"].append(str(rel))
            copy_run_files(run, target, compact=True)
            export_weights(run / "checkpoints" / "last.pt", target / "checkpoints" / "last.pt")
            out["exported"].append(str(rel))
    for study in sorted(root.glob("*/*/study.json")):
        rel = study.relative_to(root)
        if rel.parts[0] in ("runs", ".hydra"):
            continue
        (dest / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(study, dest / rel)
    return out
