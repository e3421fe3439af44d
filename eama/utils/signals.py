"""Stop a run cleanly on SIGTERM, SIGUSR1 or SIGINT: what a scheduler sends before it kills a job (SLURM's
time limit, `scancel --signal=USR1`, `#SBATCH --signal=USR1@120` for a job step; a shell's `kill`),
and Ctrl-C.
The run finishes the epoch it is in, writes last.pt (no summary.json; a signal during the last
phase's evaluation lets the run finish instead) and the command exits with 128 + the signal's
number, so a sequential sweep stops there and the same command resumes it with nothing lost. A
second signal acts as it would have without eama (SIGTERM: the process ends at once; Ctrl-C:
KeyboardInterrupt)."""
from __future__ import annotations

import contextlib
import os
import signal
import threading
from typing import Callable, Iterator

STOP_SIGNALS = (signal.SIGTERM, signal.SIGUSR1, signal.SIGINT)
# The handlers a signal has when nobody installed one: Python's own for SIGINT (KeyboardInterrupt).
_UNTOUCHED = {signal.SIGINT: (signal.SIG_DFL, signal.default_int_handler)}
_received: int | None = None  # a signal is sent to the process: the command line asks here after its run


def received() -> int | None:
    """The stop signal received during this process's last `stop_on_signals` block, if any (the
    command then exits with `exit_code` instead of going on to a sweep's next job)."""
    return _received


@contextlib.contextmanager
def stop_on_signals(request_stop: Callable[[str, int], None]) -> Iterator[None]:
    """Within the block, the first SIGTERM / SIGUSR1 / SIGINT calls `request_stop(reason, signum)`, and the
    handlers that were there before come back at once (a second signal acts as before). Signals
    whose handler someone else installed (a launcher, a test runner) are left to it; outside the
    main thread (where Python cannot install handlers) nothing changes."""
    global _received
    _received = None
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous: dict[int, object] = {}

    def restore() -> None:
        for s, h in previous.items():
            if signal.getsignal(s) is handler:  # not one someone installed meanwhile
                signal.signal(s, h)

    def handler(signum, frame):
        global _received
        _received = signum
        restore()
        request_stop(f"{signal.Signals(signum).name} received", signum)
        name = signal.Signals(signum).name
        with contextlib.suppress(OSError):  # os.write, not print: a handler may interrupt a print
            os.write(2, f"eama: {name} received: stopping after this epoch with last.pt written (send it "
                        "again to stop at once)\n".encode())

    for s in STOP_SIGNALS:
        if signal.getsignal(s) in _UNTOUCHED.get(s, (signal.SIG_DFL,)):
            previous[s] = signal.signal(s, handler)
    try:
        yield
    finally:
        restore()


def ignore_stop_signals() -> None:
    """For helper processes of a run (collector workers): the run's own process stops them after its
    epoch; a scheduler signalling every process of the job must not kill them first."""
    for s in STOP_SIGNALS:
        signal.signal(s, signal.SIG_IGN)


def exit_code(signum: int) -> int:
    """The shell's convention for a job ended by a signal."""
    return 128 + int(signum)


__all__ = ["STOP_SIGNALS", "exit_code", "ignore_stop_signals", "received", "stop_on_signals"]
