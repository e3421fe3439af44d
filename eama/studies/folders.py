"""Reading study folders (eama/studies/sweep.py writes them): which studies lie under a path, their conditions,
their runs in the pool and which of those finished. Imports nothing heavy (no torch), so that
`python -m eama.status` answers at once."""
from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

STUDY_FILE = "study.json"




class StudyError(ValueError):
    """A study setting or a study folder is not what a study run needs."""


def find_study_folders(paths: list[str | os.PathLike]) -> list[Path]:
    """Study folders (holding study.json) at or below each path, depth <= 2; StudyError for a path that
    holds none."""
    out: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise StudyError(f"{str(p)!r} does not exist")
        found = [p] if (p / STUDY_FILE).is_file() else sorted(
            {f.parent for pat in (f"*/{STUDY_FILE}", f"*/*/{STUDY_FILE}") for f in p.glob(pat)})
        if not found:
            raise StudyError(f"{str(p)!r} holds no study (no {STUDY_FILE} in it or two levels below); give a "
                             "study folder such as <root>/<study>/<scenario>, made by python -m eama.train -m +study=...")
        out += [f for f in found if f not in out]
    return out


STUDY_KEYS = ("study", "scenario", "conditions", "pool")


def read_study(folder: Path) -> dict[str, Any]:
    """A study folder's study.json; one that does not read (a hand edit, a merge conflict) is a StudyError naming it."""
    path = Path(folder) / STUDY_FILE
    try:
        doc = json.loads(path.read_text())
    except ValueError as err:
        raise StudyError(f"{path}: not valid JSON ({err}); expected an object with keys {', '.join(STUDY_KEYS)}") from None
    missing = [k for k in STUDY_KEYS if k not in doc] if isinstance(doc, dict) else list(STUDY_KEYS)
    if missing:
        raise StudyError(f"{path}: lacks {', '.join(missing)}; expected an object with keys {', '.join(STUDY_KEYS)}")
    doc["folder"] = str(folder)
    return doc


def study_runs(folder: Path) -> dict[str, list[Path]]:
    """{condition: [run folders in the pool, by seed]} of a study folder (all runs, finished or not)."""
    doc = read_study(folder)
    pool = (Path(folder) / doc["pool"]).resolve()
    out = {}
    for cond in doc["conditions"]:
        runs = [p for p in pool.glob(f"{cond}-s*") if p.is_dir() and re.fullmatch(rf"{re.escape(cond)}-s\d+", p.name)]
        out[cond] = sorted(runs, key=lambda p: int(p.name.rsplit("-s", 1)[1]))
    return out


def is_finished(run_dir: Path) -> bool:
    """summary.json exists and reads as a run's summary (a run killed while writing it resumes at its
    end and writes it again)."""
    try:
        return isinstance(json.loads((Path(run_dir) / "summary.json").read_text()), dict)
    except (OSError, ValueError):
        return False


__all__ = ["STUDY_FILE", "STUDY_KEYS", "StudyError", "find_study_folders", "is_finished", "read_study", "study_runs"]
