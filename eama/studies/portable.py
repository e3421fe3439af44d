"""Exported files name no machine's folders, and only files that are there (for eama/studies/export.py).

A training records where it ran: config.json's and the checkpoint's `run_dir`, summary.json's paths of
its checkpoints, metrics, curves and video, the config's `study.root`, an attribution's checkpoint and
output folder. In an export each such path becomes the path relative to the folder of the file that
names it ("." for that folder itself, "../../.." for the study root above a run) when the file it names
was exported, and null when it was not (stage1.pt, episode.mp4, weights left out): a clone on another
machine reads the same files, and nothing points at what is not there.
"""
from __future__ import annotations

import json
import os
import re
from pathlib import Path, PurePosixPath
from typing import Any

# A POSIX root, a Windows drive letter or a UNC share: what no other machine has.
ABSOLUTE = re.compile(r"^(/[^/\s]|[A-Za-z]:[\\/]|\\\\[^\\])")
RENAMED = {"metrics.csv": "metrics.csv.gz"}  # what an export turns a file into (eama/storage/metrics_compact.py)


def is_absolute_path(s: str) -> bool:
    return isinstance(s, str) and bool(ABSOLUTE.match(s))


def absolute_paths(obj: Any, where: str = "") -> list[str]:
    """'<key path>: <value>' for every string in `obj` (dicts and lists, nested) that is an absolute path."""
    if isinstance(obj, dict):
        return [x for k, v in obj.items() for x in absolute_paths(v, f"{where}.{k}" if where else str(k))]
    if isinstance(obj, (list, tuple)):
        return [x for i, v in enumerate(obj) for x in absolute_paths(v, f"{where}[{i}]")]
    return [f"{where}: {obj}"] if is_absolute_path(obj) else []


UP = 3  # a run folder's ancestors an export holds too: <root>/runs/<scenario>/<run> (study.root is <root>)


def _under(value: str, base: str) -> str | None:
    """`value` relative to `base` (both as recorded, POSIX or not) when it lies under it, or when it is an
    absolute path naming one of base's UP nearest ancestors ("../..": a study root is the export's root),
    else None."""
    v, b = value.replace("\\", "/").rstrip("/"), base.replace("\\", "/").rstrip("/")
    if not b or b == ".":
        return None
    if v == b:
        return "."
    if v.startswith(b + "/"):
        return v[len(b) + 1:]
    if is_absolute_path(v) and b.startswith(v + "/"):  # a machine's folder above the run; a relative setting
        # ("runs", "studies/x": where a launch directory keeps things) is not a path in the export
        depth = b[len(v) + 1:].count("/") + 1
        return "/".join([".."] * depth) if depth <= UP else None
    return None


def _exported_name(rel: str) -> str | None:
    p = PurePosixPath(rel)
    return str(p.with_name(RENAMED[p.name])) if p.name in RENAMED else None


def relative_to_folder(obj: Any, bases: list[str], folder: Path) -> Any:
    """`obj` with every string naming a path under one of `bases` (the folder as it was recorded: where the
    run was trained, where it lies now) made relative to `folder`, the export's copy of it: "." for the
    folder, the relative path of a file that is in `folder` (or its exported form, RENAMED), null for one
    that is not. Other values are kept as they are (dicts and lists are rebuilt)."""
    bases = list(dict.fromkeys(str(b) for b in bases if b))

    def fix(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: fix(x) for k, x in v.items()}
        if isinstance(v, list):
            return [fix(x) for x in v]
        if not isinstance(v, str):
            return v
        rel = next((r for r in (_under(v, b) for b in bases) if r is not None), None)
        if rel is None or rel == ".":
            return v if rel is None else "."
        return next((n for n in (rel, _exported_name(rel)) if n and (folder / n).exists()), None)

    return fix(obj)


def run_bases(run: Path, recorded: list) -> list[str]:
    """The names a run folder went by: the run_dirs its files recorded (`recorded`; a run moved to another
    folder mid-training records the first in config.json and the second in summary.json), and its path
    now, as given and resolved."""
    return [*(r for r in recorded if isinstance(r, str)), str(run), str(Path(run).resolve()), os.path.abspath(run)]


def portable_json(src: Path, dest: Path, run: Path, recorded: list | None = None) -> None:
    """Copy the JSON file `src` of `run` to `dest` (in the run's export folder), its paths under the run
    made relative to that folder (relative_to_folder); the file's other bytes as they were when nothing
    changes."""
    text = src.read_text()
    try:
        doc = json.loads(text)
    except ValueError as err:
        raise ValueError(f"{src}: not valid JSON ({err})") from None
    own = [doc.get("run_dir")] if isinstance(doc, dict) else []
    bases = run_bases(run, [*(recorded or []), *own])
    new = relative_to_folder(doc, bases, dest.parent)
    dest.write_text(text if new == doc else json.dumps(new, indent=1))  # indent 1: as the trainer writes them


__all__ = ["ABSOLUTE", "absolute_paths", "is_absolute_path", "portable_json", "relative_to_folder", "run_bases"]
