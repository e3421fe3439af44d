"""One writer per run: the fcntl locks on a run folder (torch-free, so `status` can ask about them).
"""
from __future__ import annotations

import datetime as _dt
import os
import weakref
from pathlib import Path

WRITER_LOCK = ".writer.lock"  # in a run folder: held by the one process training it (WriterLock)


class RunDirError(FileExistsError):
    """The run folder exists and is not empty (runs are never overwritten)."""


class RunLockedError(RunDirError):
    """Another process is training this run folder (one writer per run)."""


_HELD: set[str] = set()  # the lock files this process holds: fcntl locks belong to the process, not the handle


def held_here(path: Path) -> bool:
    """Whether this process holds the lock on `path` (a probe must not open it: closing any descriptor of
    a file releases the process's fcntl lock on it)."""
    return str(Path(path).resolve()) in _HELD


class ProcessLock:
    """An exclusive fcntl lock on `path`, held until `release` (or the process ends: the kernel frees
    the lock of a dead process, so a stale lock file is simply taken over); the file names the holder.
    RunLockedError, naming the holder, when another process holds it, or this one (two Experiments of
    one run in a notebook: fcntl would grant the second, and its release would free the first's)."""

    def __init__(self, path: Path, run_dir: Path) -> None:
        import fcntl

        self.path, self._file = Path(path), None
        key = str(self.path.resolve())
        if key in _HELD:
            raise RunLockedError(f"run folder {str(run_dir)!r} is being trained by this process already (pid "
                                 f"{os.getpid()}); one writer per run: close that one first (Experiment.close)")
        f = open(self.path, "a+")
        try:
            fcntl.lockf(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            holder = f.read().strip() or "a process that has not named itself yet"
            f.close()
            raise RunLockedError(f"run folder {str(run_dir)!r} is being trained by another process ({holder}); one "
                                 "writer per run: wait for it to end, or stop it (SIGTERM stops it after its epoch, "
                                 "last.pt written) and resume then") from None
        f.seek(0)
        f.truncate()
        f.write(f"host {os.uname().nodename} pid {os.getpid()} since {_dt.datetime.now().isoformat(timespec='seconds')}\n")
        f.flush()
        self._file, self._key = f, key
        _HELD.add(key)
        # a lock dropped without release (an Experiment never closed): collecting it closes the file, which frees
        # the fcntl lock, so the record goes with it
        self._forget = weakref.finalize(self, _HELD.discard, key)

    def release(self) -> None:
        import fcntl

        if self._file is not None:
            fcntl.lockf(self._file, fcntl.LOCK_UN)
            self._file.close()
            self._file = None
            self._forget()  # the record goes now, and not again when this object is collected (a new holder's)


def WriterLock(run_dir: Path) -> ProcessLock:  # noqa: N802 - reads as the lock it returns
    """One writer per run folder: the ProcessLock on <run>/.writer.lock, taken before the process
    writes anything there."""
    return ProcessLock(Path(run_dir) / WRITER_LOCK, run_dir)
