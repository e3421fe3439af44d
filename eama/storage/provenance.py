"""Which code produced a run: the git commit (plus a dirty flag) and the machine, per (re)start.

`code_version()` asks git about the checkout holding this package (`git rev-parse HEAD`,
`git status --porcelain`); outside a git checkout (an installed wheel, a copied tree on a cluster,
no git binary) it falls back to the environment variable EAMA_CODE_VERSION if set, else records
{"commit": null} with the reason. It never raises and never takes long (2 s timeout per call).

`record_session(run_dir, counters)` appends one entry per start or resume to <run>/provenance.json
(commit, dirty, time, host, the cores the process may use, the epoch it started at), so a run resumed
under other code says so; the report turns wall time x cores into CPU-hours.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

from eama.utils.atomic import write_atomic

PACKAGE_DIR = Path(__file__).resolve().parent
ENV_VAR = "EAMA_CODE_VERSION"
MAX_CHANGES = 20


def _git(args: list[str], cwd: Path) -> str:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=2.0,
                          check=True).stdout.strip()


def code_version(where: str | os.PathLike | None = None) -> dict[str, Any]:
    """{"commit", "dirty", "changes"?, "source": "git" | "env" | "unknown", "reason"?} of the code at `where`
    (default: this package's folder). `changes`: what makes a dirty tree differ from the commit, as `git status
    --porcelain` lines (the first MAX_CHANGES), so a reader can tell an edited module from a stray log file."""
    cwd = Path(where) if where is not None else PACKAGE_DIR
    try:
        commit = _git(["rev-parse", "HEAD"], cwd)
        # Tracked changes and untracked (not ignored) files both mean the tree is not the commit.
        # not _git(): its strip() would take the leading space of ' M file' (unstaged) and make it 'M ' (staged)
        status = subprocess.run(["git", "status", "--porcelain"], cwd=cwd, capture_output=True, text=True,
                                timeout=2.0, check=True).stdout
        changes = [line for line in status.splitlines() if line.strip()]
        out = {"commit": commit, "dirty": bool(changes), "source": "git"}
        if changes:
            out["changes"] = changes[:MAX_CHANGES] + ([f"... {len(changes) - MAX_CHANGES} more"]
                                                      if len(changes) > MAX_CHANGES else [])
        return out
    except FileNotFoundError:
        reason = "git is not installed"
    except subprocess.CalledProcessError as err:
        reason = f"not a git checkout ({(err.stderr or '').strip().splitlines()[0] if err.stderr else err})"
    except (subprocess.TimeoutExpired, OSError) as err:
        reason = f"git did not answer ({type(err).__name__})"
    if os.environ.get(ENV_VAR):
        return {"commit": os.environ[ENV_VAR], "dirty": None, "source": "env", "reason": reason}
    return {"commit": None, "dirty": None, "source": "unknown", "reason": reason}


def available_cores() -> int:
    """Cores this process may run on (the SLURM allocation on a cluster), else os.cpu_count()."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def record_session(run_dir: str | os.PathLike, counters: dict | None = None) -> dict[str, Any]:
    """Append this (re)start to <run_dir>/provenance.json (written atomically); returns the entry."""
    counters = counters or {}
    entry = {**code_version(), "started": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
             "host": platform.node(), "cores": available_cores(), "python": platform.python_version(),
             "start_epoch": int(counters.get("epoch", 0)), "start_frames": int(counters.get("frames", 0))}
    path = Path(run_dir) / "provenance.json"
    doc = {"sessions": []}
    if path.is_file():
        try:
            doc = read_provenance(run_dir)
        except ValueError as err:  # kept beside the new record, never dropped
            kept = path.with_name(f"provenance.unreadable-{_dt.datetime.now():%Y%m%dT%H%M%S}.json")
            path.replace(kept)
            print(f"eama: {err}; kept as {kept.name}, a new record started", file=sys.stderr)
            doc = {"sessions": [], "note": f"an unreadable provenance.json was kept as {kept.name}"}
    doc.setdefault("sessions", []).append(entry)
    write_atomic(path, json.dumps(doc, indent=1))
    return entry


def read_provenance(run_dir: str | os.PathLike) -> dict[str, Any]:
    """<run_dir>/provenance.json ({"sessions": [...]}, empty when there is none); ValueError naming the
    file when it does not read as one."""
    path = Path(run_dir) / "provenance.json"
    if not path.is_file():
        return {"sessions": []}
    try:
        doc = json.loads(path.read_text())
    except ValueError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("sessions", []), list):
        raise ValueError(f"{path}: not a provenance record (expected an object with a list of sessions)")
    return doc


__all__ = ["code_version", "available_cores", "record_session", "read_provenance"]
