"""Where a campaign stands, for `python -m eama.status` (eama/status.py).

For every study folder (eama/studies/sweep.py) under the paths, one row per condition and one column per seed:
`done`, `412/800 running ~40 min left` (another process holds the run's lock, eama.studies.sweep.run_lock),
`412/800 stopped` (an unfinished run nobody is working on: the same sweep command resumes it) or `-`
(not started). Seeds are those of the runs found, plus `seeds=`. Reads only config.json and
metrics.csv (the epoch timings); never creates, locks or changes anything (a
run's lock is asked about with F_GETLK, not taken).

"""
from __future__ import annotations

import fcntl
import json
import struct
import time
from pathlib import Path
from typing import Any

RECENT = 25  # epochs whose timings estimate the time left
FLOCK = "hhqqi4x"  # Linux's struct flock: l_type, l_whence, l_start, l_len, l_pid (and padding)


def lock_held(run_dir: Path) -> bool:
    """True when a process (another, or this one) holds the run's sweep lock (eama.studies.sweep.run_lock)
    or its writer lock (eama.storage.run_folder.WriterLock). Asked with F_GETLK, which takes no lock:
    probing by taking it could make a job that starts at that moment skip its run. A lock this process
    holds is answered without opening its file (eama.storage.locks.held_here): closing the probe's
    descriptor would release it (POSIX)."""
    from eama.storage.locks import WRITER_LOCK, held_here  # torch-free: status imports no torch

    for f in (run_dir.parent / ".locks" / f"{run_dir.name}.lock", run_dir / WRITER_LOCK):  # a sweep's, a run's own
        if not f.is_file():
            continue
        if held_here(f):
            return True
        probe = struct.pack(FLOCK, fcntl.F_WRLCK, 0, 0, 0, 0)  # the whole file, as lockf(LOCK_EX) locks it
        with open(f, "rb") as fh:
            try:
                answer = fcntl.fcntl(fh, fcntl.F_GETLK, probe)
            except OSError:
                continue
        if struct.unpack(FLOCK, answer)[0] != fcntl.F_UNLCK:
            return True
    return False


def epoch_times(run_dir: Path) -> dict[int, float]:
    """{epoch: collect + train seconds} from metrics.csv (the epochs trained so far); ValueError naming
    the file and line when metrics.csv holds a row that is not one."""
    from eama.storage.metrics_log import read_metrics

    try:
        m = read_metrics(run_dir)
    except (OSError, KeyError):
        return {}
    out: dict[int, float] = {}
    for name in ("time/collect_s", "time/train_s"):
        for e, v in m.get(name, []):
            out[e] = out.get(e, 0.0) + v
    return out


def run_state(run_dir: Path) -> dict[str, Any]:
    """{"state": finished | running | stopped | missing, "epoch", "epochs", "left_s"} of one pool run."""
    from eama.studies.folders import is_finished

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return {"state": "missing"}
    if is_finished(run_dir):
        return {"state": "finished"}
    running = lock_held(run_dir)
    try:
        epochs = int(json.loads((run_dir / "config.json").read_text())["train"]["epochs"])
    except FileNotFoundError:
        epochs = None
    except (OSError, ValueError, KeyError, TypeError) as err:
        return {"state": "broken", "running": running,
                "problem": f"{run_dir / 'config.json'}: not a readable config ({type(err).__name__}: {err})"}
    try:
        times = epoch_times(run_dir)
    except ValueError as err:  # a row that is not one, in the middle of metrics.csv
        return {"state": "broken", "running": running, "problem": str(err)}
    epoch = max(times, default=0)
    state = {"state": "running" if running else "stopped", "epoch": epoch, "epochs": epochs,
             "left_s": None}
    recent = [times[e] for e in sorted(times)[-RECENT:]]
    if state["state"] == "running" and epochs and recent:
        state["left_s"] = (epochs - epoch) * sum(recent) / len(recent)
    return state


def _cell(s: dict[str, Any]) -> str:
    if s["state"] == "finished":
        return "done"
    if s["state"] == "missing":
        return "-"
    if s["state"] == "broken":
        return "BROKEN (below)"
    text = f"{s['epoch']}/{s['epochs'] or '?'} {s['state']}"
    return text + (f" ~{s['left_s'] / 60:.0f} min left" if s.get("left_s") is not None else "")


def campaign_status(paths: list[str | Path], seeds: list[int] = ()) -> list[dict[str, Any]]:
    """One entry per study folder: {"study", "scenario", "folder", "rows": [{"label", "matchup", "runs": {seed: state}}]}."""
    from eama.studies.folders import find_study_folders, read_study, study_runs

    out = []
    states: dict[Path, dict[str, Any]] = {}  # a run shared by several studies is read once

    def state(run_dir: Path) -> dict[str, Any]:
        if run_dir not in states:
            states[run_dir] = run_state(run_dir)
        return states[run_dir]

    for folder in find_study_folders(paths):
        doc = read_study(folder)
        found = study_runs(folder)
        all_seeds = sorted({int(p.name.rsplit("-s", 1)[1]) for runs in found.values() for p in runs} | set(seeds))
        pool = (folder / doc["pool"]).resolve()
        rows = [{"label": label, "matchup": m,
                 "runs": {s: state(pool / f"{m}-s{s}") for s in all_seeds}}
                for m, label in doc["conditions"].items()]
        out.append({"study": doc["study"], "scenario": doc["scenario"], "folder": str(folder), "pool": str(pool),
                    "seeds": all_seeds, "rows": rows})
    return out


def format_status(entries: list[dict[str, Any]]) -> str:
    L = []
    states: dict[str, int] = {}
    for e in entries:
        L.append(f"{e['study']} / {e['scenario']}  ({e['folder']})")
        cells = [[_cell(r["runs"][s]) for s in e["seeds"]] for r in e["rows"]]
        w = max([len(r["label"]) for r in e["rows"]] + [9])
        m = max([len(r["matchup"]) for r in e["rows"]] + [7])
        cw = [max([len(c[k]) for c in cells] + [4]) for k in range(len(e["seeds"]))]
        L.append(f"  {'condition':{w}s}  {'matchup':{m}s}  "
                 + "  ".join(f"{'s' + str(s):{cw[k]}s}" for k, s in enumerate(e["seeds"])).rstrip())
        for r, c in zip(e["rows"], cells):
            L.append(f"  {r['label']:{w}s}  {r['matchup']:{m}s}  "
                     + "  ".join(f"{x:{cw[k]}s}" for k, x in enumerate(c)).rstrip())
    seen: dict[str, dict] = {}  # a run shared by several studies is counted once
    for e in entries:
        for r in e["rows"]:
            for s, st in r["runs"].items():
                seen[f"{e['pool']}/{r['matchup']}-s{s}"] = st
    for st in seen.values():
        states[st["state"]] = states.get(st["state"], 0) + 1
    order = ("finished", "running", "stopped", "broken", "missing")
    L.append(f"runs: {len(seen)} distinct; " + ", ".join(f"{k} {states[k]}" for k in order if k in states)
             + f" ({time.strftime('%Y-%m-%d %H:%M')})")
    for run, st in seen.items():
        if st["state"] == "broken":
            L.append(f"  broken: {run}: {st['problem']}")
    return "\n".join(L)
