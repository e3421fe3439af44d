"""The compact metrics of an exported run (`metrics.csv.gz`): the long metrics.csv turned wide and gzip'd.

A training appends metrics.csv in the long layout (`epoch,frames,phase,name,value`, one row per metric
and epoch: appending a new metric needs no new column). An export writes the same values wide, one row
per (epoch, frames, phase) and one column per metric, an empty cell where a metric was not logged, and
gzips it. Why: the long layout repeats every metric's name and epoch on each row; wide, a 3 vs 2 laptop
run (800 epochs, 73 metrics) is 153 kB gzip'd against 311 kB long gzip'd (mean of the revision-1 campaign's
21 runs; xz would give 127 kB, but gzip is in every Python and every toolbox: `zcat`, `pandas.read_csv`).
Each value keeps its text as logged, so reading either layout gives the same numbers; a file whose values
would not come back alike (a metric logged twice in one epoch and phase) is written long, as it is.
"""
from __future__ import annotations

import csv
import gzip
import io
from pathlib import Path

HEADER = ["epoch", "frames", "phase", "name", "value"]  # the long layout (eama/storage/metrics_log.py)
KEYS = HEADER[:3]  # what a wide row is keyed by


def is_wide(header: list[str]) -> bool:
    return header[:3] == KEYS and header != HEADER and len(header) > 3


def to_long(rows: list[list[str]]) -> list[list[str]]:
    """Wide rows (header first) as long ones (header first), each value's text kept; a row of another
    width is kept as it is, for the reader to name."""
    return to_long_lines(rows)[0]


def to_long_lines(rows: list[list[str]]) -> tuple[list[list[str]], list[int]]:
    """`to_long`, and the wide file's line (1-based) that each long row comes from, so that a reader
    names the line of the file it was given."""
    header, out, lines = rows[0], [list(HEADER)], [1]
    names = header[3:]
    for line, r in enumerate(rows[1:], start=2):
        if len(r) != len(header):
            out.append(r)
            lines.append(line)
            continue
        long = [[*r[:3], n, v] for n, v in zip(names, r[3:]) if v != ""]
        out += long
        lines += [line] * len(long)
    return out, lines


def to_wide(rows: list[list[str]]) -> list[list[str]] | None:
    """Long rows (header first) as wide ones, or None when the wide file would not read back the same
    (a metric twice under one key, a metric named like a key column, a row that is not five fields)."""
    body = rows[1:]
    if rows[:1] != [HEADER] or any(len(r) != 5 for r in body):
        return None
    names = list(dict.fromkeys(r[3] for r in body))
    if set(names) & set(KEYS) or names == HEADER[3:]:
        return None
    col = {n: 3 + i for i, n in enumerate(names)}
    wide: dict[tuple[str, str, str], list[str]] = {}
    for e, f, ph, n, v in body:
        row = wide.setdefault((e, f, ph), [e, f, ph] + [""] * len(names))
        if row[col[n]] != "" or v == "":
            return None
        row[col[n]] = v
    out = [KEYS + names, *wide.values()]
    return out if by_metric(to_long(out)) == by_metric(rows) else None


def by_metric(rows: list[list[str]]) -> dict[str, list[tuple[str, ...]]]:
    """Each metric's (epoch, frames, phase, value) of long rows (header first) in file order: what a reader
    of either layout gets (a row that is not five fields is no metric's)."""
    out: dict[str, list[tuple[str, ...]]] = {}
    for r in rows[1:]:
        if len(r) == 5:
            out.setdefault(r[3], []).append((r[0], r[1], r[2], r[4]))
    return out


def write_compact(src: Path, dest: Path) -> bool:
    """metrics.csv -> metrics.csv.gz, wide (long when wide would not read back the same); reproducible (no
    time or name in the gzip header), so exporting an unchanged run leaves its file unchanged. True when
    written wide."""
    with open(src, newline="") as f:
        text = f.read()
    if text and not text.endswith(("\n", "\r")):  # a torn last line (a run killed mid-write; an export of a
        text = text[:max(text.rfind("\n"), text.rfind("\r")) + 1]  # run in flight): left out, as readers and resume do
    rows = list(csv.reader(text.splitlines()))
    wide = to_wide(rows)
    if wide is None:
        data = text.encode()
    else:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(wide)
        data = buf.getvalue().encode()
    with open(dest, "wb") as raw, gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0, compresslevel=9) as f:
        f.write(data)
    return wide is not None


__all__ = ["HEADER", "KEYS", "by_metric", "is_wide", "to_long", "to_long_lines", "to_wide", "write_compact"]
