"""A run's metrics: the long-format metrics.csv (epoch, frames, phase, name, value), wandb (offline
unless turned online) and the readers the report, the curves and the tests use; an exported run's
metrics.csv.gz (wide, eama/storage/metrics_compact.py) reads alike.

A resumed run first drops the rows its killed predecessor logged after the checkpoint it resumes
from (and a torn last line), so every epoch is logged once.
"""
from __future__ import annotations

import collections
import csv
import gzip
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from eama.storage.metrics_compact import HEADER, by_metric, is_wide, to_long_lines, write_compact
from eama.utils.atomic import atomic_file, write_atomic

if TYPE_CHECKING:  # a type only: the readers below stay importable without torch (eama.status)
    from eama.schema.config import Config


class MetricsLog:
    """Writes config.json/config.yaml once, then one CSV row per finite scalar metric (and the same
    to wandb when `logger.wandb`). `counters` is the run's live counters dict (epoch, frames)."""

    def __init__(self, run_dir: Path, cfg: Config, counters: dict) -> None:
        self.run_dir, self.cfg, self.counters = Path(run_dir), cfg, counters
        self.csv_path = self.run_dir / "metrics.csv"
        self._file = self._csv = self._wandb = None
        self.is_open = False

    def open(self, resumed_epoch: int | None = None, pending_eval: str | None = None) -> None:
        """`resumed_epoch`: the epoch of the checkpoint a resumed run continues (rows after it are
        dropped); `pending_eval`: a phase whose end-of-phase evaluation rows are dropped too."""
        cfg = self.cfg
        write_atomic(self.run_dir / "config.json", json.dumps(cfg.to_dict(), indent=1))
        try:
            from omegaconf import OmegaConf

            write_atomic(self.run_dir / "config.yaml", OmegaConf.to_yaml(OmegaConf.create(cfg.to_dict())))
        except Exception:  # the JSON copy is authoritative
            pass
        if resumed_epoch is not None and self.csv_path.exists():
            truncate_metrics(self.csv_path, resumed_epoch, pending_eval)
        new = not self.csv_path.exists()
        if cfg.logger.csv:
            self._file = open(self.csv_path, "a", newline="")
            self._csv = csv.writer(self._file)
            if new:
                self._csv.writerow(HEADER)
                self._file.flush()  # a reader (eama.status) sees a metrics.csv with no rows yet, not a broken one
        if cfg.logger.wandb and cfg.logger.wandb_mode != "disabled":
            import wandb

            self._wandb = wandb.init(project=cfg.logger.project, mode=cfg.logger.wandb_mode, dir=str(self.run_dir),
                                     name=self.run_dir.name, config=cfg.to_dict(), reinit="finish_previous")
        self.is_open = True

    def log(self, metrics: dict[str, Any], phase: str) -> None:
        c = self.counters
        if self._file is not None:
            for k, v in metrics.items():
                if isinstance(v, (int, float)) and np.isfinite(v):  # e.g. no rate over 0 episodes
                    self._csv.writerow([c["epoch"], c["frames"], phase, k, f"{float(v):.6g}"])
            self._file.flush()
        if self._wandb is not None:
            self._wandb.log({k: v for k, v in metrics.items() if isinstance(v, (int, float)) and np.isfinite(v)},
                            step=c["epoch"])

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
        if self._wandb is not None:
            self._wandb.finish()
            self._wandb = None
        self.is_open = False


def parse_row(r: list[str]) -> tuple[int, int, str, str, float] | None:
    """One metrics.csv row as (epoch, frames, phase, name, value), or None where it is not one."""
    if len(r) != 5:
        return None
    try:
        return int(r[0]), int(r[1]), r[2], r[3], float(r[4])
    except ValueError:
        return None


COMPACT = "metrics.csv.gz"  # how exported runs store it: wide and gzip'd (eama/storage/metrics_compact.py)


def metrics_path(run_dir: str | os.PathLike) -> Path:
    """A run's metrics file: metrics.csv (a run being trained, or resumable) or, in an exported run,
    metrics.csv.gz; metrics.csv when neither exists (the error then names it)."""
    raw = Path(run_dir) / "metrics.csv"
    compact = Path(run_dir) / COMPACT
    return compact if not raw.is_file() and compact.is_file() else raw


def _read_text(path: Path) -> str:
    if path.name.endswith(".gz"):
        with gzip.open(path, "rt", newline="") as f:
            return f.read()
    with open(path, newline="") as f:
        return f.read()


def _rows(csv_path: Path) -> tuple[list[list[str]], bool, list[int]]:
    """metrics.csv's rows (long) without a torn last line, whether there was one (no newline: a write
    cut by a kill, whose fields may still parse, e.g. a value cut from 0.123 to 0.12), and each row's
    line in the file (a wide file's row holds many long ones)."""
    text = _read_text(csv_path)
    rows = list(csv.reader(text.splitlines()))
    torn = bool(text) and not text.endswith(("\n", "\r"))
    rows = rows[:-1] if torn else rows
    if rows and is_wide(rows[0]):
        long, lines = to_long_lines(rows)
        return long, torn, lines
    return rows, torn, list(range(1, len(rows) + 1))


def restore_long(run_dir: str | os.PathLike) -> bool:
    """An exported unfinished run's metrics.csv.gz back as the metrics.csv a training appends to (long,
    each value's text as logged) and the .gz removed (one format per run), before a resume; nothing
    when the .gz is not there. True when it restored. Both files there: the .gz goes when metrics.csv
    holds the same values (a restore cut short), else ValueError naming both (an export copied over an
    older folder of the run: which one to resume from is not for eama to guess)."""
    raw, compact = Path(run_dir) / "metrics.csv", Path(run_dir) / COMPACT
    if not compact.is_file():
        return False
    rows, _, _ = _rows(compact)
    if raw.is_file():
        held = _rows(raw)[0]
        if by_metric(held) != by_metric(rows):
            last = [max((int(r[0]) for r in rs[1:] if r and r[0].isdigit()), default=0) for rs in (held, rows)]
            raise ValueError(f"{run_dir} holds both metrics.csv (to epoch {last[0]}) and {COMPACT} (to epoch "
                             f"{last[1]}) with other rows: keep the one this run resumes from and delete the other")
        compact.unlink()
        return False
    with atomic_file(raw, "w", newline="") as f:
        csv.writer(f).writerows(rows)
    compact.unlink()
    return True


def truncate_metrics(csv_path: Path, epoch: int, pending_eval: str | None = None) -> None:
    """Drop the rows a killed run logged after its last checkpoint (epochs > `epoch`), the rows of
    a phase-end evaluation it had not finished (`pending_eval`: that phase's eval/* rows at
    `epoch`) and a torn last line: the resumed run logs them again. Rewritten atomically. Says so
    when the file ends before the checkpoint's epoch (rows lost with a copy made before it)."""
    rows, torn, lines = _rows(csv_path)
    parsed = [parse_row(r) for r in rows[1:]]
    for i, r, row in zip(lines[1:], rows[1:], parsed):  # a kill tears only the last line
        if row is None:
            raise ValueError(f"{csv_path}, line {i}: {','.join(r)!r} is not a row of {','.join(HEADER)}; resume "
                             "drops nothing it cannot account for: fix or delete that line, then resume")

    def keep_row(r: list[str], row: tuple) -> bool:
        if row[0] > epoch:
            return False  # logged after the checkpoint
        return not (pending_eval and row[0] == epoch and r[2] == pending_eval and r[3].startswith("eval/"))

    keep = rows[:1] + [r for r, row in zip(rows[1:], parsed) if keep_row(r, row)]
    last = max((int(r[0]) for r in keep[1:]), default=0)
    if last < epoch:
        print(f"eama: {csv_path}: its last row is at epoch {last}, the checkpoint at {epoch}: epochs "
              f"{last + 1}-{epoch} have no metrics (was the file copied before the checkpoint?)", file=sys.stderr)
    if len(keep) == len(rows) and not torn:
        return
    with atomic_file(csv_path, "w", newline="") as f:
        csv.writer(f).writerows(keep)
    dropped = len(rows) + torn - len(keep)
    print(f"eama: metrics.csv: dropped {dropped} rows logged after the last checkpoint "
          f"(epoch {epoch}) or torn by a kill; they are logged again", file=sys.stderr)


def read_metrics(run_dir: str | os.PathLike, phase: str | None = None) -> dict[str, list[tuple[int, float]]]:
    """metrics.csv (long format) -> {name: [(epoch, value), ...]}, optionally of one curriculum phase.
    A torn last line (a run killed mid-write, or one being written) is left out; any other row that
    is not one is an error naming the file and line."""
    path = metrics_path(run_dir)
    rows, _, lines = _rows(path)
    if rows[:1] != [HEADER]:
        raise ValueError(f"{path}: not a metrics.csv (its first line should be {','.join(HEADER)})")
    out: dict[str, list[tuple[int, float]]] = collections.defaultdict(list)
    for i, r in zip(lines[1:], rows[1:]):
        row = parse_row(r)
        if row is None:
            raise ValueError(f"{path}, line {i}: {','.join(r)!r} is not a row of {','.join(HEADER)}")
        if phase is None or row[2] == phase:
            out[row[3]].append((row[0], row[4]))
    return out


def metric_phases(run_dir: str | os.PathLike) -> list[str]:
    """The curriculum phases logged in metrics.csv, in order of appearance."""
    text = _read_text(metrics_path(run_dir))
    return list(dict.fromkeys(row["phase"] for row in csv.DictReader(text.splitlines())))  # either layout: a phase column


__all__ = ["COMPACT", "HEADER", "MetricsLog", "metric_phases", "metrics_path", "parse_row", "read_metrics", "restore_long",
           "truncate_metrics", "write_compact"]
