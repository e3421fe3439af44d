"""Atomic file writes: a kill leaves the old file or the new one, never half of one.

Each write goes through its own temporary file (`.<name>.<random>.tmp`, made by `tempfile.mkstemp` in the
target's folder, so `os.replace` never crosses a file system), so two writers of one file never share a
temp file: each replaces the target whole and the last one wins. A write that fails removes its temp
file; a kill leaves it behind for `eama.storage.run_folder.remove_temp_files` (every temp name matches `.*.tmp`).
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any


def _read_umask() -> int:
    mask = os.umask(0o077)  # reading the umask means setting it: put back at once (once, at import)
    os.umask(mask)
    return mask


UMASK = _read_umask()


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, mode: str = "w", **open_kwargs: Any) -> Iterator[IO]:
    """Open a fresh temporary file beside `path` for writing; on a clean exit it is flushed, fsynced and
    moved onto `path`; on an exception it is removed and `path` is left as it was."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_file: mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        f = os.fdopen(fd, mode, **open_kwargs)
    except BaseException:
        os.close(fd)
        os.unlink(tmp)
        raise
    try:
        with f:
            os.fchmod(f.fileno(), 0o666 & ~UMASK)  # mkstemp makes 0600; the file gets the mode open() would give it
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_atomic(path: str | os.PathLike, text: str) -> None:
    """Write a small text file atomically (see atomic_file)."""
    with atomic_file(path, "w") as f:
        f.write(text)


__all__ = ["atomic_file", "write_atomic"]
